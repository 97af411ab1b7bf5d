"""The files of one walk: ``summary.json`` and ``timeseries.csv`` (the layout of ``exo-sim walk``).

``timeseries.csv``: one row per 10 ms control step; ``time_s``, then per joint of ``hip_l,
hip_r, knee_l, knee_r, ankle_l, ankle_r`` the angle (rad, 5 decimals), the velocity (rad/s, 4
decimals) and the biological moment (N*m, 3 decimals), the exo torque of the four exo joints
(N*m) and the vertical ground reaction force of each foot (N).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from exo_sim.core.walk.walk import records_arrays, WalkResult

_JOINTS = ('hip_l', 'hip_r', 'knee_l', 'knee_r', 'ankle_l', 'ankle_r')


def timeseries_header() -> list[str]:
    """Column names of ``timeseries.csv``."""
    return (['time_s'] + [f'{n}_angle_rad' for n in _JOINTS]
            + [f'{n}_velocity_rad_s' for n in _JOINTS] + [f'{n}_bio_nm' for n in _JOINTS]
            + [f'{n}_exo_nm' for n in _JOINTS[:4]] + ['grf_l_n', 'grf_r_n'])


def write_walk_files(out: str | Path, result: WalkResult) -> Path:
    """Write ``out/summary.json`` and ``out/timeseries.csv`` of ``result``; return ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'summary.json').write_text(json.dumps(result.summary, indent=2) + '\n')
    arr = records_arrays(result.records)
    with open(out / 'timeseries.csv', 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(timeseries_header())
        for i in range(len(arr['time_s'])):
            w.writerow([f'{arr["time_s"][i]:.3f}']
                       + [f'{v:.5f}' for v in arr['angle_rad'][i]]
                       + [f'{v:.4f}' for v in arr['velocity_rad_s'][i]]
                       + [f'{v:.3f}' for v in arr['bio_nm'][i]]
                       + [f'{v:.3f}' for v in arr['exo_nm'][i]]
                       + [f'{v:.1f}' for v in arr['grf_n'][i]])
    return out


def read_timeseries(path: str | Path) -> dict[str, np.ndarray]:
    """Return the columns of a ``timeseries.csv`` as float arrays, by column name."""
    with open(path) as f:
        rows = list(csv.reader(f))
    head, data = rows[0], np.array(rows[1:], dtype=float).reshape(-1, len(rows[0]))
    return {name: data[:, i] for i, name in enumerate(head)}
