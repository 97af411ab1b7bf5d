"""Publish a trained policy: copy a run's export to models/<name>/ with a complete model card.

The card gets the training record (command, steps, wall time, seed, curriculum, last log rows,
library versions) and the measured walk results (``exo-sim walk-table`` output), so the card
says what the policy achieves, not what it was meant to.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
import shutil

from exo_controller.core.mlp_folder import environment_versions
from exo_sim.core.errors import PolicyFileError
from exo_sim.core.hcn.policy import CARD_FILE, load_policy, WEIGHTS_FILE


def read_training_logs(log_paths: list[Path], up_to_steps: int | None = None) -> list[dict]:
    """Concatenate ``progress.csv`` files of consecutive runs, rows with steps <= up_to_steps.

    A later file takes over at its first row: earlier rows at or beyond that step count (a
    run that went on past the checkpoint the next run resumed from) are dropped.
    """
    rows: list[dict] = []
    for path in log_paths:
        new = list(csv.DictReader(open(path))) if Path(path).is_file() else []
        if not new:
            raise PolicyFileError(str(path), 'no training log')
        first = int(new[0]['steps'])
        rows = [r for r in rows if int(r['steps']) < first] + new
    if up_to_steps is not None:
        rows = [r for r in rows if int(r['steps']) <= up_to_steps]
    return rows


def _layouts(folder: Path) -> dict:
    """Return load_policy's layout keywords for the human a policy was trained for.

    A myoleg policy (card ``training.config.human``) has the MyoLeg environment's layouts.
    """
    try:
        human = json.loads((folder / CARD_FILE).read_text())['training']['config']['human']
    except (OSError, ValueError, KeyError, TypeError):
        return {}  # the planar layouts; load_policy reports an unreadable card
    if human != 'myoleg':
        return {}
    from exo_sim.core.hcn import myoleg_env
    return {'observation_names': myoleg_env.OBS_NAMES,
            'action_names': myoleg_env.ACTION_NAMES}


def publish_policy(run_dir: str | Path, out_dir: str | Path, *, table: dict | None,
                   command: str, notes: str = '', policy_dir: str | Path | None = None,
                   log_paths: list[str | Path] | None = None) -> Path:
    """Copy ``run_dir/policy_latest`` (or ``policy_dir``) to ``out_dir`` and complete its card.

    :param table: parsed table.json of a walk-table run (or None).
    :param command: the training command line(s), recorded verbatim.
    :param policy_dir: an exported policy to publish instead of ``policy_latest`` (e.g. a
        checkpoint export of ``exo-sim select-hcn``); the log is cut at its steps.
    :param log_paths: the progress.csv files of every job that led to it, oldest first
        (default: ``run_dir/progress.csv``).
    :raises PolicyFileError: the run has no exported policy or no log.
    """
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    src = Path(policy_dir) if policy_dir is not None else run_dir / 'policy_latest'
    layouts = _layouts(src)
    load_policy(src, **layouts)  # validates
    out_dir.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src / WEIGHTS_FILE, out_dir / WEIGHTS_FILE)
    card = json.loads((src / CARD_FILE).read_text())
    logs = [Path(p) for p in (log_paths or [run_dir / 'progress.csv'])]
    steps = card.get('training', {}).get('steps') if policy_dir is not None else None
    rows = read_training_logs(logs, steps)
    if not rows:
        raise PolicyFileError(str(logs[-1]), 'no training log rows')
    wall_s = 0.0
    prev = 0.0
    for r in rows:  # wall_s restarts at 0 in each resumed job
        w = float(r['wall_s'])
        if w < prev:
            wall_s += prev
        prev = w
    wall_s += prev
    card['training'].update({
        'command': command, 'algorithm': 'PPO (stable-baselines3)',
        'total_env_steps': int(rows[-1]['steps']), 'wall_time_s': round(wall_s, 1),
        'control_rate_hz': 100.0, 'env_steps_per_second_mean': round(
            int(rows[-1]['steps']) / max(wall_s, 1e-9), 1),
        'last_log_rows': rows[-5:],
        'log_file': ', '.join(str(p) for p in logs) + ' (not committed)',
        'hardware': '1 CPU core (shared 2-core machine), torch 1 thread',
    })
    card['versions'] = environment_versions()
    card['licence_note'] = ('imitates Schwartz 2008 normative gait (CC-BY-SA, '
                            'data/schwartz2008/README.md)')
    if table is not None:
        rows_t = table['rows']
        duration = table['duration_s']
        ok = [r for r in rows_t if not r['fell'] and r['time_walked_s'] >= duration - 1e-6]
        card['results'] = {'walk_table': table, 'walks_without_fall': len(ok),
                           'walks_total': len(rows_t), 'duration_s': duration}
    card['notes'] = notes
    (out_dir / CARD_FILE).write_text(json.dumps(card, indent=2) + '\n')
    load_policy(out_dir, **layouts)
    return out_dir
