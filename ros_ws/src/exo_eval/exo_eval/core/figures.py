"""PNG figures of the paper's Figs 3-7 from aggregated phase profiles and the metrics document.

matplotlib with the Agg backend (no display), fixed size and dpi, and PNG metadata without the
``Software`` entry, so identical inputs give identical files. Torque panels show the predicted
mean curve rescaled to the GT amplitude range preserving zero
(:func:`exo_eval.core.gait.rescale_to_reference`); power panels show unscaled W/kg. Shading is
the SD over subjects. Signs: flexion-positive (the paper draws hip flexion negative).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use('Agg')

import matplotlib.pyplot as plt  # noqa: E402  (backend must be chosen first)
import numpy as np  # noqa: E402

from exo_eval.core.gait import PHASE_PERCENT, rescale_to_reference  # noqa: E402
from exo_eval.core.table1 import column_label, conditions_of, table1_entries  # noqa: E402


@dataclass(frozen=True)
class FigureInfo:
    """A written figure: file name stem, caption and path."""

    name: str
    caption: str
    path: Path


DPI = 100
PANELS = (('hip_torque', 'Hip torque (N*m/kg)'), ('knee_torque', 'Knee torque (N*m/kg)'),
          ('hip_power', 'Hip power (W/kg)'), ('knee_power', 'Knee power (W/kg)'))
DELAY_CONDITIONS = ('level_1.2', 'incline_5', 'decline_5')


def _save(fig, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, format='png', metadata={'Software': None})
    plt.close(fig)


def _label(cond: str) -> str:
    return column_label(cond)


def _curve(profile: dict, name: str, who: str, rescale: bool) -> tuple[np.ndarray, np.ndarray]:
    mean = profile['curves'][name][who]['mean']
    sd = profile['curves'][name][who]['sd']
    if rescale and who == 'pred' and name.endswith('torque'):
        gt = profile['curves'][name]['gt']['mean']
        if np.all(np.isfinite(gt)) and np.all(np.isfinite(mean)):
            scaled, pos, neg = rescale_to_reference(reference=gt, predicted=mean)
            sd = sd * np.where(mean > 0, pos, neg)
            mean = scaled
    return mean, sd


def _profile_grid(entries: list[tuple[str, dict]], title: str, path: Path) -> None:
    """2 x 2 panels, one color per condition: prediction solid, GT dashed, SD shaded."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), sharex=True)
    colors = plt.get_cmap('viridis')(np.linspace(0.0, 0.9, max(len(entries), 1)))
    for ax, (name, ylabel) in zip(axes.ravel(), PANELS):
        for color, (label, prof) in zip(colors, entries):
            for who, style in (('pred', '-'), ('gt', '--')):
                mean, sd = _curve(prof, name, who, rescale=True)
                if not np.all(np.isfinite(mean)):
                    continue
                ax.plot(PHASE_PERCENT, mean, style, color=color, lw=1.5,
                        label=f'{label} {"Pred" if who == "pred" else "GT"}')
                if who == 'pred':
                    ax.fill_between(PHASE_PERCENT, mean - sd, mean + sd, color=color,
                                    alpha=0.15, lw=0)
        ax.axhline(0.0, color='0.6', lw=0.6)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel('Gait cycle (%) from maximum hip flexion')
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc='lower center', ncol=min(len(labels), 6), fontsize=8)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.08, 1, 0.96))
    _save(fig, path)


def _pick(aggregated: dict, cond: str, delay: float, roles: tuple[str, ...],
          document: dict) -> dict | None:
    """Return the aggregated profile of ``cond`` at ``delay`` for the model Table 1 uses."""
    chosen = table1_entries(document)
    if 'mismatch' in roles:
        key = (cond, 'ecn_level', delay)
        return aggregated.get(key)
    entry = chosen.get(cond)
    if entry is None:
        return None
    return aggregated.get((cond, entry['model'], delay))


def _baseline(aggregated: dict) -> float | None:
    delays = sorted({k[2] for k in aggregated})
    if not delays:
        return None
    return 0.0 if 0.0 in delays else delays[0]


def power_bars(document: dict, path: Path) -> bool:
    """Fig. 6: MP / MPP / MNP of prediction vs GT with SD bars; rows speeds and ramps."""
    chosen = table1_entries(document)
    groups = [[c for c in conditions_of(document, env) if c in chosen]
              for env in ('level', 'incline')]
    groups[1] += [c for c in conditions_of(document, 'decline') if c in chosen]
    groups = [g for g in groups if g]
    if not groups:
        return False
    fig, axes = plt.subplots(len(groups), 2, figsize=(12, 3.8 * len(groups)), squeeze=False)
    quantities = ('MP', 'MPP', 'MNP')
    for row, conds in enumerate(groups):
        for col, joint in enumerate(('hip', 'knee')):
            ax = axes[row, col]
            x = np.arange(len(conds))
            width = 0.13
            for qi, q in enumerate(quantities):
                for wi, (who, hatch) in enumerate((('pred', ''), ('gt', '//'))):
                    means = [chosen[c]['power'][joint][who].get(q) for c in conds]
                    sds = [chosen[c]['sd']['power'][joint][who].get(q) for c in conds]
                    means = np.array([np.nan if m is None else m for m in means])
                    sds = np.array([0.0 if s is None else s for s in sds])
                    offset = (qi * 2 + wi - 2.5) * width
                    ax.bar(x + offset, means, width, yerr=sds, capsize=2,
                           color=f'C{qi}', alpha=0.9 if who == 'pred' else 0.45,
                           hatch=hatch, edgecolor='0.2', lw=0.4,
                           label=f'{q} {"Pred" if who == "pred" else "GT"}')
            ax.set_xticks(x, [_label(c) for c in conds])
            ax.axhline(0.0, color='0.3', lw=0.6)
            ax.set_ylabel(f'{joint.capitalize()} power (W/kg)')
            ax.grid(alpha=0.3, axis='y')
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='lower center', ncol=6, fontsize=8)
    fig.suptitle('Mean power MP, mean positive MPP, mean negative MNP (mean ± SD over subjects)')
    fig.tight_layout(rect=(0, 0.06, 1, 0.95))
    _save(fig, path)
    return True


def delay_sweep(aggregated: dict, document: dict, path: Path) -> bool:
    """Fig. 7: predicted power at each torque delay vs the zero-delay baseline and GT."""
    chosen = table1_entries(document)
    rows = []
    for cond in DELAY_CONDITIONS:
        entry = chosen.get(cond)
        if entry is None:
            continue
        delays = sorted(k[2] for k in aggregated if k[0] == cond and k[1] == entry['model'])
        if len(delays) >= 2:
            rows.append((cond, entry['model'], delays))
    if not rows:
        return False
    fig, axes = plt.subplots(len(rows), 2, figsize=(11, 3.2 * len(rows)), squeeze=False)
    for r, (cond, model, delays) in enumerate(rows):
        greens = plt.get_cmap('Greens')(np.linspace(0.45, 0.95, max(len(delays) - 1, 1)))
        for c, name in enumerate(('hip_power', 'knee_power')):
            ax = axes[r, c]
            base = aggregated[(cond, model, delays[0])]
            gt_mean, gt_sd = _curve(base, name, 'gt', rescale=False)
            ax.plot(PHASE_PERCENT, gt_mean, 'k--', lw=1.5, label='GT')
            ax.fill_between(PHASE_PERCENT, gt_mean - gt_sd, gt_mean + gt_sd, color='0.5',
                            alpha=0.15, lw=0)
            pred, _ = _curve(base, name, 'pred', rescale=False)
            ax.plot(PHASE_PERCENT, pred, color='C0', lw=1.5,
                    label=f'Baseline Pred ({delays[0]:g} s)')
            for color, d in zip(greens, delays[1:]):
                pred, _ = _curve(aggregated[(cond, model, d)], name, 'pred', rescale=False)
                ax.plot(PHASE_PERCENT, pred, color=color, lw=1.2,
                        label=f'Pred dt = {d * 1000:g} ms')
            ax.axhline(0.0, color='0.6', lw=0.6)
            ax.set_title(f'{_label(cond)}: {name.split("_")[0]} power ({model})', fontsize=10)
            ax.set_ylabel('W/kg')
            ax.grid(alpha=0.3)
            if r == len(rows) - 1:
                ax.set_xlabel('Gait cycle (%)')
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='lower center', ncol=len(labels), fontsize=8)
    fig.suptitle('Predicted power with torque delays vs zero delay and GT')
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    _save(fig, path)
    return True


def make_figures(document: dict, aggregated: dict, fig_dir: str | Path) -> list[FigureInfo]:
    """Draw every figure the data allows into ``fig_dir``.

    :param document: the metrics document (model choice per condition, power bars).
    :param aggregated: :func:`exo_eval.core.records.aggregate_profiles` output (may be empty:
        then only Fig. 6 is drawn).
    :returns: the figures written, in paper order.
    """
    fig_dir = Path(fig_dir)
    written: list[FigureInfo] = []
    base = _baseline(aggregated)

    def add(name: str, caption: str) -> None:
        written.append(FigureInfo(name, caption, fig_dir / f'{name}.png'))

    if base is not None:
        level = [(_label(c), p) for c in conditions_of(document, 'level')
                 if (p := _pick(aggregated, c, base, ('matched',), document)) is not None]
        if level:
            _profile_grid(level, 'Level-ground walking: inferred (Pred) vs GT',
                          fig_dir / 'fig3_level_profiles.png')
            add('fig3_level_profiles', 'Fig. 3: torque and power profiles, level-ground speeds')
        ramp_conds = conditions_of(document, 'incline') + conditions_of(document, 'decline')
        ramps = [(_label(c), p) for c in ramp_conds + ['level_1.2']
                 if (p := _pick(aggregated, c, base, ('matched',), document)) is not None]
        if any(lab != _label('level_1.2') for lab, _ in ramps):
            _profile_grid(ramps, 'Ramp walking: inferred (Pred) vs GT, with level 1.2 m/s',
                          fig_dir / 'fig4_ramp_profiles.png')
            add('fig4_ramp_profiles', 'Fig. 4: torque and power profiles, ramps and level 1.2 '
                'm/s')
        mism = [(_label(c), p) for c in ramp_conds
                if (p := _pick(aggregated, c, base, ('mismatch',), document)) is not None]
        if mism:
            _profile_grid(mism, 'Mismatch: level-ground model ecn_level on ramps vs GT',
                          fig_dir / 'fig5_mismatch_profiles.png')
            add('fig5_mismatch_profiles', 'Fig. 5: level-ground model on ramps (mismatch)')
    if power_bars(document, fig_dir / 'fig6_power_bars.png'):
        add('fig6_power_bars', 'Fig. 6: MP, MPP, MNP of prediction and GT (mean ± SD)')
    if delay_sweep(aggregated, document, fig_dir / 'fig7_delay_power.png'):
        add('fig7_delay_power', 'Fig. 7: power profiles under torque delays')
    return written
