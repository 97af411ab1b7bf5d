"""ECN single-sample inference: torch eager vs TorchScript vs numpy, same weights.

One (33,) float64 feature vector -> (4,) normalized torques, the node's hot path. Each form is
timed in interleaved rounds (so a busy neighbour on the shared CPU hits every form alike); the
figure per form is the median over rounds of the mean call time of a round, in microseconds.
All forms use one thread (as the node does) and float64 weights (as stored).
"""

from __future__ import annotations

import os
import time

import numpy as np

from bench.stats import median, min_median_max, ratio

ROUNDS = 15
CALLS_PER_ROUND = 2000
TOLERANCE = 1e-6


def _forms(seed: int = 11):
    import torch
    from exo_controller.core.ecn_torch import make_network
    from exo_controller.core.network import NumpyEcn
    torch.set_num_threads(1)
    net = make_network(seed).eval()
    numpy_net = NumpyEcn(net.state_dict())
    example = torch.zeros(1, 33, dtype=torch.float64)
    with torch.no_grad():
        scripted = torch.jit.trace(net, example)
        scripted = torch.jit.optimize_for_inference(torch.jit.freeze(scripted.eval())) \
            if hasattr(torch.jit, 'optimize_for_inference') else scripted

    def eager(x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.from_numpy(x).reshape(1, -1))[0].numpy()

    def torchscript(x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return scripted(torch.from_numpy(x).reshape(1, -1))[0].numpy()

    return {'torch_eager': eager, 'torchscript': torchscript, 'numpy': numpy_net}


def run(rounds: int = ROUNDS, calls: int = CALLS_PER_ROUND) -> dict:
    """Time the three forms; returns the ``inference_us`` figures and their agreement."""
    forms = _forms()
    rng = np.random.default_rng(0)
    inputs = rng.uniform(-1.0, 1.0, size=(64, 33))
    inputs[:, -1] = 0.025
    outputs = {name: np.stack([f(x) for x in inputs]) for name, f in forms.items()}
    max_diff = max(float(np.max(np.abs(out - outputs['numpy']))) for out in outputs.values())
    per_round: dict[str, list[float]] = {name: [] for name in forms}
    load_before = os.getloadavg()[0]
    x = inputs[0].copy()
    for name, f in forms.items():  # warm-up (TorchScript profiles its first calls)
        for _ in range(200):
            f(x)
    for r in range(rounds):
        order = list(forms) if r % 2 == 0 else list(reversed(forms))
        for name in order:
            f = forms[name]
            t0 = time.perf_counter_ns()
            for _ in range(calls):
                f(x)
            per_round[name].append((time.perf_counter_ns() - t0) / calls / 1e3)
    us = {name: round(median(v), 2) for name, v in per_round.items()}
    load = [round(load_before, 2), round(os.getloadavg()[0], 2)]
    fastest = min(us, key=us.get)
    return {
        'inference_us': us,
        'inference_max_abs_diff': max_diff,
        'inference_match': bool(max_diff <= TOLERANCE),
        'inference_fastest': fastest,
        'inference_numpy_speedup_vs_eager': round(ratio(us['torch_eager'], us['numpy']), 2),
        'inference_settings': {'rounds': rounds, 'calls_per_round': calls, 'threads': 1,
                               'dtype': 'float64'},
        'inference_spread_us': {name: min_median_max(v, 2) for name, v in per_round.items()},
        'inference_load_average_1m': {'min': min(load), 'max': max(load)},
    }
