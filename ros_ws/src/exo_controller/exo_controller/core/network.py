"""The ECN multilayer perceptron: 33 -> 64 -> 64 -> 64 -> 4, ReLU, tanh (paper Eq. 1).

This module needs no torch: :data:`ARCHITECTURE` (what a model card must state, and the tensor
shapes a model file must hold) and :class:`NumpyEcn`, the float64 numpy forward pass that
control and evaluation run. The torch module of the same network, for training and saving, is
:class:`exo_controller.core.ecn_torch.EcnMlp` (importing torch costs about 1.6 s CPU of a
process's start-up, so it stays out of the processes that only run models).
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

from exo_controller.core.features import N_FEATURES, N_JOINTS

HIDDEN_SIZES: tuple[int, ...] = (64, 64, 64)
ARCHITECTURE = {
    'input_dim': N_FEATURES,
    'hidden_sizes': list(HIDDEN_SIZES),
    'hidden_activation': 'relu',
    'output_activation': 'tanh',
    'output_dim': N_JOINTS,
}


class NumpyEcn:
    """Float64 numpy forward pass of an :class:`~exo_controller.core.ecn_torch.EcnMlp`'s weights.

    :param state_dict: the module's ``state_dict()`` (torch tensors) or the same names as arrays.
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
    if hasattr(value, 'detach'):  # a torch tensor, converted without importing torch here
        return value.detach().cpu().double().numpy().copy()
    return np.asarray(value, dtype=np.float64).copy()
