"""The ECN multilayer perceptron: 33 -> 64 -> 64 -> 64 -> 4, ReLU, tanh (paper Eq. 1).

The torch module is used for training and batch inference; :class:`NumpyEcn` evaluates the same
weights in float64 numpy for single-sample control (no torch dispatch overhead on the hot path).
Outputs are normalized torques in [-1, 1]; multiply by ``max_torque_nm`` for N*m.

Single-sample control uses :meth:`NumpyEcn.forward_one`: the same BLAS product (``ndarray.dot``
into a buffer calls the same gemv as ``@``; tested bitwise), bias add, ReLU and tanh as
:meth:`NumpyEcn.__call__`, written into buffers made once, with the least call overhead numpy
offers (the ``dot`` method rather than the dispatching ``np.dot`` function, positional
``out``, a 0-d zero). Plain Python is no alternative for the layers: a
64 x 64 product is 4096 multiply-adds, hundreds of microseconds in the interpreter, and a
different summation order than BLAS.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from exo_controller.core.features import N_FEATURES, N_JOINTS

HIDDEN_SIZES: tuple[int, ...] = (64, 64, 64)
ARCHITECTURE = {
    'input_dim': N_FEATURES,
    'hidden_sizes': list(HIDDEN_SIZES),
    'hidden_activation': 'relu',
    'output_activation': 'tanh',
    'output_dim': N_JOINTS,
}


class EcnMlp(nn.Module):
    """ECN policy network ``a_e = pi(s_e)``.

    Input (B, 33) features (see :mod:`exo_controller.core.features`); output (B, 4) normalized
    torques in [-1, 1], joint order :data:`~exo_controller.core.features.JOINT_NAMES`.
    """

    def __init__(self) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = N_FEATURES
        for hidden in HIDDEN_SIZES:
            layers += [nn.Linear(width, hidden), nn.ReLU()]
            width = hidden
        layers += [nn.Linear(width, N_JOINTS), nn.Tanh()]
        self.net = nn.Sequential(*layers)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """Map (B, 33) features to (B, 4) normalized torques."""
        return self.net(features)


def make_network(seed: int) -> EcnMlp:
    """Return a freshly initialized network; weights depend only on ``seed``."""
    generator_state = torch.random.get_rng_state()
    torch.manual_seed(seed)
    try:
        return EcnMlp().double()
    finally:
        torch.random.set_rng_state(generator_state)


class NumpyEcn:
    """Float64 numpy forward pass of an :class:`EcnMlp`'s weights.

    :param state_dict: the module's ``state_dict()`` (tensors or arrays).
    """

    def __init__(self, state_dict: dict) -> None:
        self.weights: list[np.ndarray] = []
        self.biases: list[np.ndarray] = []
        n_linear = len(HIDDEN_SIZES) + 1
        for k in range(n_linear):
            idx = 2 * k  # Linear layers sit at even positions of the Sequential
            self.weights.append(_to_numpy(state_dict[f'net.{idx}.weight']))
            self.biases.append(_to_numpy(state_dict[f'net.{idx}.bias']))
        # ``w.T`` views as in __call__: the same BLAS call (transpose flag, strides), same bits
        layers = [(w.T, b, np.empty(w.shape[0])) for w, b in zip(self.weights, self.biases)]
        self._hidden_layers = tuple(layers[:-1])
        self._output_layer = layers[-1]
        self._zero = np.zeros(())

    def __call__(self, features: np.ndarray) -> np.ndarray:
        """Map (33,) or (B, 33) features to (4,) or (B, 4) normalized torques."""
        x = np.asarray(features, dtype=np.float64)
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = x @ w.T + b
            x = np.tanh(x) if k == last else np.maximum(x, 0.0)
        return x

    def forward_one(self, features: np.ndarray) -> np.ndarray:
        """Map one (33,) float64 feature array to (4,) normalized torques, allocation-free.

        Bit-identical to :meth:`__call__` on the same vector. The result is a buffer of this
        object, overwritten by the next call: copy it to keep it.
        """
        add, relu, zero = np.add, np.maximum, self._zero
        x = features
        for w_t, b, out in self._hidden_layers:
            x.dot(w_t, out)  # the method: np.dot's array-function dispatch costs ~0.5 us
            add(out, b, out)
            relu(out, zero, out=out)
            x = out
        w_t, b, out = self._output_layer
        x.dot(w_t, out)
        add(out, b, out)
        return np.tanh(out, out)


def _to_numpy(value) -> np.ndarray:
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().double().numpy().copy()
    return np.asarray(value, dtype=np.float64).copy()
