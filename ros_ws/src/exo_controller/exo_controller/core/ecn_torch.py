"""The ECN as a torch module, for training and for saving models (imports torch).

:class:`EcnMlp` is the network of :data:`~exo_controller.core.network.ARCHITECTURE`
(33 -> 64 -> 64 -> 64 -> 4, ReLU, tanh; paper Eq. 1) as an ``nn.Sequential`` whose Linear
layers sit at even positions (``net.0``, ``net.2``, ...): the state-dict names of a model's
``weights.safetensors``. Evaluation and control need no torch: they run the same weights in
numpy (:class:`~exo_controller.core.network.NumpyEcn`), loaded by
:func:`~exo_controller.core.model_io.load_model`; this module is kept apart so that they do not
import torch (about 1.6 s CPU of a process's start-up).
"""

from __future__ import annotations

import torch
from torch import nn

from exo_controller.core.features import N_FEATURES, N_JOINTS
from exo_controller.core.network import HIDDEN_SIZES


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
