"""The vectorized evaluation paths equal straightforward reference implementations.

- :func:`exo_eval.core.metrics.lagged_sums` (prefix-sum and FFT paths) against a loop over the
  pairs of every row and lag: all six sums within 1e-12 relative to the sums' scale;
- :func:`exo_eval.core.metrics.batch_arrays` (what the trial records are built from) against
  a per-delay, per-column brute force with ``np.corrcoef`` and :func:`metrics.power_stats` on
  explicitly concatenated samples: coefficients and powers within 1e-12, lags, counts and
  coverage exactly;
- :func:`exo_eval.core.inference.forward_normalized` against the numpy network's call: bit for
  bit (and the torch module within 1e-13).
"""

import dataclasses

import numpy as np
import pytest
import torch
from scipy.ndimage import gaussian_filter1d

from exo_controller.core.ecn_torch import make_network
from exo_controller.core.features import build_feature_windows, HISTORY_LEN, sample_in_range
from exo_controller.core.model_io import load_model, save_model
from exo_controller.core.safety import clamp_torque

from exo_eval.core import inference, metrics
from exo_eval.core.synthetic import synthetic_trial

TOL = 1e-12


def smooth(shape, seed, sigma=5.0):
    rng = np.random.default_rng(seed)
    return gaussian_filter1d(rng.standard_normal(shape), sigma, axis=-1)


def reference_lagged_sums(ref, pred, max_lag, n_center):
    """Loop version of lagged_sums: shift by the valid mean over the last ``n_center`` axes,
    then for every row and lag sum the six moments over the pairs valid in both."""
    shape = np.broadcast_shapes(ref.shape, pred.shape)

    def shifted(sig):
        sig = np.asarray(sig, dtype=np.float64)
        lead = sig.shape[:sig.ndim - n_center]
        out = np.array(sig)
        for idx in np.ndindex(*lead):
            block = sig[idx]
            out[idx] = block - block[np.isfinite(block)].mean()
        return np.broadcast_to(out, shape)

    x, y = shifted(ref), shifted(pred)
    n = shape[-1]
    lags = range(-max_lag, max_lag + 1)
    out = np.zeros((6,) + shape[:-1] + (len(lags),))
    for idx in np.ndindex(*shape[:-1]):
        for j, k in enumerate(lags):
            t = np.arange(max(0, -k), min(n, n - k))
            a, b = x[idx][t], y[idx][t + k]
            ok = np.isfinite(a) & np.isfinite(b)
            a, b = a[ok], b[ok]
            out[(slice(None),) + idx + (j,)] = [a.size, a.sum(), b.sum(), a @ a, b @ b, a @ b]
    return out


def assert_sums_close(fast, slow):
    assert fast.shape == slow.shape
    np.testing.assert_array_equal(fast[0], slow[0])               # pair counts: exact
    for q in range(1, 6):
        # sums of centred values can be ~0: compare to the scale of that quantity's sums
        scale = max(np.abs(slow[q]).max(), np.abs(slow[3 + (q == 2)]).max() if q < 3 else 0)
        np.testing.assert_allclose(fast[q], slow[q], rtol=0, atol=TOL * scale)
    r_fast, r_slow = metrics.r_from_sums(fast), metrics.r_from_sums(slow)
    np.testing.assert_array_equal(np.isnan(r_fast), np.isnan(r_slow))
    np.testing.assert_allclose(r_fast, r_slow, rtol=0, atol=TOL, equal_nan=True)


@pytest.mark.parametrize('n', [600, 60])
def test_prefix_sum_path_equals_loop(n):
    """Runs only (warm-up + torque delay at the start, NaN tails): the prefix-sum path."""
    ref = smooth((4, 2, n), 1) + np.array([0.3, 0.1])[:, None]     # legs: different means
    ref[1, 0, n - 7:] = np.nan
    ref[2, :, :2] = np.nan
    pred = 0.6 * np.roll(ref, 2, axis=-1) + 0.2 * smooth((3, 4, 2, n), 2) + 5.0
    pred = np.nan_to_num(pred, nan=1.0)
    for d in range(3):
        pred[d, ..., :HISTORY_LEN - 1 + 5 * d] = np.nan
    fast = metrics.lagged_sums(reference=ref, predicted=pred, max_lag=20, center_axes=(-2, -1))
    assert_sums_close(fast, reference_lagged_sums(ref, pred, 20, 2))
    # broadcast the other way round and a single centre axis
    fast = metrics.lagged_sums(reference=pred, predicted=ref, max_lag=7)
    assert_sums_close(fast, reference_lagged_sums(pred, ref, 7, 1))
    fast = metrics.lagged_sums(reference=ref, predicted=pred, max_lag=0)
    assert_sums_close(fast, reference_lagged_sums(ref, pred, 0, 1))
    # a size-1 axis broadcast against several predictions, and plain 1-D signals
    one = ref[:1, 0]
    fast = metrics.lagged_sums(reference=one, predicted=pred[:, 0, 0], max_lag=9)
    assert_sums_close(fast, reference_lagged_sums(one, pred[:, 0, 0], 9, 1))
    fast = metrics.lagged_sums(reference=ref[0, 0], predicted=pred[2, 0, 0], max_lag=9)
    assert_sums_close(fast, reference_lagged_sums(ref[0, 0], pred[2, 0, 0], 9, 1))


def test_fft_path_equals_loop():
    """Masks with holes (a dropped force-plate run, missing commands): the FFT path."""
    n = 500
    ref = smooth((4, 2, n), 3)
    ref[3, 1, 100:140] = np.nan
    pred = 0.5 * ref + 0.3 * smooth((2, 4, 2, n), 4) - 2.0
    pred[0, 0, 0, 250:260] = np.nan
    pred[1, ..., :8] = np.nan
    fast = metrics.lagged_sums(reference=ref, predicted=pred, max_lag=20, center_axes=(-2, -1))
    assert_sums_close(fast, reference_lagged_sums(ref, pred, 20, 2))


@pytest.fixture(scope='module')
def model(tmp_path_factory):
    folder = tmp_path_factory.mktemp('fast') / 'ecn_level'
    save_model(folder, make_network(21), name='ecn_level', terrain='level',
               training={'command': 'pytest'})
    return load_model(folder)


def brute_peak(r_by_lag, max_lag):
    """Largest coefficient, ties to the smallest |lag| then the negative one."""
    best, best_lag = np.nan, np.nan
    for k in sorted(range(-max_lag, max_lag + 1), key=lambda k: (abs(k), k)):
        r = r_by_lag[k + max_lag]
        if np.isfinite(r) and not (r <= best):
            best, best_lag = r, k / 100.0
    return best, best_lag


def brute_arrays(trial, preds, delays_s, max_lag):
    """Per delay and column: explicit pairs, np.corrcoef, metrics.power_stats."""
    gt = np.where(trial.valid, trial.moment_nm_kg, np.nan)
    vel = trial.velocity_rad_s
    n = len(trial.time_s)
    cols = [[j] for j in range(4)] + [[0, 1], [2, 3]]
    out = {'r0': [], 'peak': [], 'lag': [], 'gt': [], 'pred': [], 'n_valid': [],
           'coverage': []}
    for pred, delay in zip(preds, delays_s):
        pred = pred / trial.mass_kg
        pairs = {'torque': (gt, pred), 'power': (gt * vel, pred * vel)}
        r0, peak, lag = [], [], []
        by_col = []
        for quantity in ('torque', 'power'):
            for legs in cols[:4]:
                by_col.append((quantity, legs))
        for legs in cols[4:]:
            by_col.append(('torque', legs))
        for legs in cols[4:]:
            by_col.append(('power', legs))
        for quantity, legs in by_col:
            a_all, b_all = pairs[quantity]
            r_by_lag = []
            for k in range(-max_lag, max_lag + 1):
                t = np.arange(max(0, -k), min(n, n - k))
                a = np.concatenate([a_all[t, j] for j in legs])
                b = np.concatenate([b_all[t + k, j] for j in legs])
                ok = np.isfinite(a) & np.isfinite(b)
                r_by_lag.append(np.corrcoef(a[ok], b[ok])[0, 1] if ok.sum() > 1 else np.nan)
            r0.append(r_by_lag[max_lag])
            p, lg = brute_peak(r_by_lag, max_lag)
            peak.append(p)
            lag.append(lg)
        out['r0'].append(r0)
        out['peak'].append(peak)
        out['lag'].append(lag)
        gp, pp = pairs['power']
        for who, sig in (('gt', gp), ('pred', pp)):
            row = []
            for legs in cols:
                a = np.concatenate([gp[:, j] for j in legs])
                b = np.concatenate([pp[:, j] for j in legs])
                both = np.isfinite(a) & np.isfinite(b)
                s = metrics.power_stats(np.concatenate([sig[:, j] for j in legs])[both])
                row.append([s.mp, s.mpp, s.mnp])
            out[who].append(row)
        both_rows = np.isfinite(gp) & np.isfinite(pp)
        out['n_valid'].append(int(both_rows.all(axis=1).sum()))
        skip = HISTORY_LEN - 1 + int(round(delay * 100))
        expected = np.isfinite(gt[skip:])
        out['coverage'].append((expected & np.isfinite(pred[skip:])).sum() / expected.sum())
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize('nan_run', [None, (120, 170)])
def test_batch_arrays_equal_brute_force(model, nan_run):
    trial = synthetic_trial('S01', 1.2, duration_s=5.0, mass_kg=71.0, seed=8, nan_run=nan_run)
    gt = inference.delay_torque(0.8 * inference.predict_torque_nm(model, trial), 0.03)
    gt = np.where(np.isfinite(gt), gt, 0.0) / trial.mass_kg + 0.05 * smooth((4, 500), 9, 2.0).T
    gt[np.where(~trial.valid)] = np.nan
    trial = dataclasses.replace(trial, moment_nm_kg=gt, valid=np.isfinite(gt))
    torque = inference.predict_torque_nm(model, trial)
    torque[300:310, 1] = np.nan                       # a few missing commands
    delays = (0.0, 0.05, 0.1, 0.15)
    preds = [inference.delay_torque(torque, d) for d in delays]
    fast = metrics.batch_arrays(trial, preds, delays_s=delays, max_lag_s=0.2)
    slow = brute_arrays(trial, preds, delays, 20)
    np.testing.assert_allclose(fast.r0, slow['r0'], rtol=0, atol=TOL)
    np.testing.assert_allclose(fast.peak, slow['peak'], rtol=0, atol=TOL)
    np.testing.assert_array_equal(fast.lag_s, slow['lag'])
    for who in ('gt', 'pred'):
        np.testing.assert_allclose(fast.power[who].transpose(1, 2, 0), slow[who], rtol=0,
                                   atol=TOL)
    np.testing.assert_array_equal(fast.n_valid, slow['n_valid'])
    np.testing.assert_array_equal(fast.coverage, slow['coverage'])


def test_forward_is_the_module_bit_for_bit(model):
    trial = synthetic_trial('S02', 1.8, duration_s=3.0, seed=5)
    features = build_feature_windows(trial.angle_rad, trial.velocity_rad_s, 0.025)
    np.testing.assert_array_equal(inference.forward_normalized(model.numpy_net, features),
                                  model.numpy_net(features))
    with torch.no_grad():
        module = model.network(torch.from_numpy(features)).numpy()
    np.testing.assert_allclose(inference.forward_normalized(model.numpy_net, features), module,
                               rtol=0, atol=1e-13)


def test_predict_equals_the_plain_pipeline(model):
    """Numpy network call, clamp, zeroed bad windows, warm-up fill: the same bits."""
    trial = synthetic_trial('S03', 1.2, duration_s=2.0, seed=6)
    angle, velocity = trial.angle_rad.copy(), trial.velocity_rad_s.copy()
    angle[40, 1] = np.inf
    velocity[90, 2] = -45.0
    ok = np.array([sample_in_range(a, v) for a, v in zip(angle, velocity)])
    features = build_feature_windows(np.where(ok[:, None], angle, 0.0),
                                     np.where(ok[:, None], velocity, 0.0), 0.025)
    normalized = model.numpy_net(features)
    expected = clamp_torque(normalized * model.max_torque_nm, model.max_torque_nm)
    for bad in np.flatnonzero(~ok):
        expected[bad:bad + HISTORY_LEN] = 0.0
    expected[:HISTORY_LEN - 1] = np.nan
    np.testing.assert_array_equal(inference.samples_in_range(angle, velocity), ok)
    np.testing.assert_array_equal(inference.predict_torque_nm_arrays(model, angle, velocity),
                                  expected)
    clean = inference.predict_torque_nm(model, trial, warmup_fill=0.0)
    assert np.all(np.isfinite(clean)) and np.any(clean != 0)
