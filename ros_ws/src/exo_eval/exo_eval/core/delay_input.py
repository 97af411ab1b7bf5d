"""How an ECN's output shifts with its delay input (0-150 ms) on one trial.

For each delay input d the model's torque on the trial is inferred (batch inference,
``network_delay_s = d``; no torque delay). Per joint (hips and knees, both legs averaged):

- ``lead_ms``: the time shift L that maximizes the Pearson r between out_d(t) and
  out_0(t + L) (positive = out_d is ahead of the zero-delay output, i.e. it predicts later
  moments), sub-sample by a parabola through the peak;
- ``r_gt_zero_lag`` and ``gt_peak_lag_ms``: Pearson r with the ground-truth biological moment at
  zero lag, and the lag of the peak correlation (positive = the torque leads the moment);
- ``rms_nm``, and the mean positive / negative power ``tau * omega / mass`` (W/kg) as in the
  paper's Eq. 3-4, to compare with its torque-delay experiment (Fig. 7).

The trial is a bag or an ``exo-sim walk`` timeseries.csv (:func:`timeseries_trial`).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from exo_eval.core.errors import InputFileError
from exo_eval.core.trial import Trial

#: Delay inputs of the study, s.
DELAYS_S = (0.0, 0.025, 0.05, 0.075, 0.1, 0.125, 0.15)
#: Largest lag of the lagged correlations, samples (400 ms at 100 Hz).
MAX_LAG = 40
RATE_HZ = 100.0
#: Body mass of exo_sim's median body, kg: the default for a simulated timeseries.
SIM_MEDIAN_MASS_KG = 75.35

_JOINTS = ('hip_l', 'hip_r', 'knee_l', 'knee_r')


def lagged_r(x: np.ndarray, y: np.ndarray, max_lag: int = MAX_LAG) -> np.ndarray:
    """Pearson r of x(t) with y(t + L) for L = -max_lag..max_lag (NaN rows ignored).

    :returns: (2 * max_lag + 1,) correlations; NaN where fewer than 11 pairs or no variance.
    """
    out = np.full(2 * max_lag + 1, np.nan)
    n = len(x)
    for i, lag in enumerate(range(-max_lag, max_lag + 1)):
        a = x[max(0, -lag):n - max(0, lag)]
        b = y[max(0, lag):n - max(0, -lag)]
        ok = np.isfinite(a) & np.isfinite(b)
        if ok.sum() > 10 and np.std(a[ok]) > 0 and np.std(b[ok]) > 0:
            out[i] = np.corrcoef(a[ok], b[ok])[0, 1]
    return out


def peak_lag_ms(r: np.ndarray) -> float:
    """Lag of the maximum of :func:`lagged_r` output in ms, refined by a parabola."""
    i = int(np.nanargmax(r))
    frac = 0.0
    if 0 < i < len(r) - 1 and np.all(np.isfinite(r[i - 1:i + 2])):
        den = r[i - 1] - 2 * r[i] + r[i + 1]
        frac = 0.5 * (r[i - 1] - r[i + 1]) / den if den != 0 else 0.0
    return float((i - MAX_LAG + frac) * 1000.0 / RATE_HZ)


def timeseries_trial(path: str | Path, mass_kg: float = SIM_MEDIAN_MASS_KG) -> Trial:
    """Return a Trial from an ``exo-sim walk`` timeseries.csv (moment = bio / mass, N*m/kg).

    :raises InputFileError: the file is missing, or lacks a column of a joint.
    """
    try:
        with open(path) as f:
            rows = list(csv.reader(f))
    except OSError as exc:
        raise InputFileError(str(path), f'cannot read the timeseries: {exc}') from exc
    col = {n: i for i, n in enumerate(rows[0])} if rows else {}
    need = ['time_s'] + [f'{n}_{s}' for s in ('angle_rad', 'velocity_rad_s', 'bio_nm')
                         for n in _JOINTS]
    missing = [c for c in need if c not in col]
    if missing:
        raise InputFileError(str(path), f'expected exo-sim walk timeseries columns, missing '
                             f'{missing}')
    data = np.array(rows[1:], dtype=float)

    def pick(suffix: str) -> np.ndarray:
        return data[:, [col[f'{n}_{suffix}'] for n in _JOINTS]]

    moment = pick('bio_nm') / mass_kg
    return Trial(subject='SIM', condition='level_1.2', speed_mps=None, slope_deg=0.0,
                 mass_kg=mass_kg, time_s=data[:, col['time_s']], angle_rad=pick('angle_rad'),
                 velocity_rad_s=pick('velocity_rad_s'), moment_nm_kg=moment,
                 valid=np.isfinite(moment), metadata={'source': str(path)})


def infer_delays(model, trial: Trial) -> dict[float, np.ndarray]:
    """Return the model's (N, 4) torque in N*m on ``trial`` for every delay input of DELAYS_S."""
    from exo_eval.core.inference import predict_torque_nm
    return {d: predict_torque_nm(model, trial, delay_s=d) for d in DELAYS_S}


def delay_rows(trial: Trial, outs: dict[float, np.ndarray]) -> list[dict]:
    """One row per delay input: lead, zero-lag r with the ground truth, RMS, powers per joint."""
    gt = trial.moment_nm_kg
    rows = []
    for d in outs:
        row = {'delay_input_s': d}
        for joint, cols in (('hip', (0, 1)), ('knee', (2, 3))):
            lead = [peak_lag_ms(lagged_r(outs[d][:, c], outs[0.0][:, c])) for c in cols]
            r0 = [lagged_r(outs[d][:, c], gt[:, c])[MAX_LAG] for c in cols]
            gl = [peak_lag_ms(lagged_r(outs[d][:, c], gt[:, c])) for c in cols]
            power = outs[d][:, list(cols)] / trial.mass_kg * trial.velocity_rad_s[:, list(cols)]
            ok = np.isfinite(power)
            row[joint] = {'lead_ms': round(float(np.mean(lead)), 1),
                          'r_gt_zero_lag': round(float(np.mean(r0)), 3),
                          'gt_peak_lag_ms': round(float(np.mean(gl)), 1),
                          'rms_nm': round(float(np.sqrt(np.nanmean(outs[d][:, list(cols)] ** 2))),
                                          2),
                          'mpp_w_kg': round(float(np.sum(np.where(ok & (power > 0), power, 0))
                                                  / ok.sum()), 4),
                          'mnp_w_kg': round(float(np.sum(np.where(ok & (power < 0), power, 0))
                                                  / ok.sum()), 4)}
        rows.append(row)
    return rows


def delay_document(model_path: str, source: str, trial: Trial, rows: list[dict],
                   weights_sha256: str | None = None) -> dict:
    """Return the delay_input.json document: rows, the right leg's GT power, the hip lead slope.

    :param weights_sha256: the model card's weights digest, recorded beside the model path.
    """
    gt_power = trial.moment_nm_kg * trial.velocity_rad_s
    ok = np.isfinite(gt_power)
    gt_stats = {}
    for j, c in (('hip', 1), ('knee', 3)):
        pw = gt_power[:, c]
        n_ok = ok[:, c].sum()
        gt_stats[j] = {'mpp_w_kg': round(float(np.sum(np.where(ok[:, c] & (pw > 0), pw, 0))
                                               / n_ok), 4),
                       'mnp_w_kg': round(float(np.sum(np.where(ok[:, c] & (pw < 0), pw, 0))
                                               / n_ok), 4)}
    slope = np.polyfit([r['delay_input_s'] * 1000 for r in rows],
                       [r['hip']['lead_ms'] for r in rows], 1)[0]
    return {'model': str(model_path), 'weights_sha256': weights_sha256, 'bag': str(source),
            'rows': rows,
            'gt_power_right_leg': gt_stats, 'hip_lead_per_delay_ms_per_ms': round(float(slope), 3)}


def draw_delay_figure(path: str | Path, trial: Trial, outs: dict[float, np.ndarray],
                      rows: list[dict]) -> None:
    """Right hip/knee torque over 5-7.5 s per delay input, and the lead vs the delay input."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    t = trial.time_s
    win = (t >= 5.0) & (t < 7.5)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    cmap = plt.get_cmap('viridis')
    for ax, c, name in ((axes[0], 1, 'hip_flexion_r'), (axes[1], 3, 'knee_flexion_r')):
        for k, d in enumerate(outs):
            ax.plot(t[win], outs[d][win, c], color=cmap(k / (len(outs) - 1)),
                    label=f'delay input {d * 1000:.0f} ms')
        gt = trial.moment_nm_kg[win, c]
        scale = np.nanmax(np.abs(outs[0.0][win, c])) / max(np.nanmax(np.abs(gt)), 1e-9)
        ax.plot(t[win], gt * scale, 'k--', label='GT moment (scaled)')
        ax.set_title(f'{name}: ECN torque')
        ax.set_xlabel('time (s)')
        ax.set_ylabel('N*m')
    axes[0].legend(fontsize=7)
    d_ms = [r['delay_input_s'] * 1000 for r in rows]
    axes[2].plot(d_ms, [r['hip']['lead_ms'] for r in rows], 'o-', label='hip')
    axes[2].plot(d_ms, [r['knee']['lead_ms'] for r in rows], 's-', label='knee')
    axes[2].plot([0, 150], [0, 150], 'k:', label='lead = delay input')
    axes[2].set_xlabel('delay input (ms)')
    axes[2].set_ylabel('output lead vs delay input 0 (ms)')
    axes[2].set_title('time shift of the ECN output')
    axes[2].legend()
    fig.suptitle(f'{trial.subject} {trial.condition}: ECN output vs its delay input')
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
