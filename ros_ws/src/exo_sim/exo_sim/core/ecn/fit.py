"""ECN fitting primitives: the loss of paper Eq. 2, input standardization, the Adam fit.

Used by the training loop (:mod:`exo_sim.core.ecn.training`, targets = simulated biological
moments) and by the distillation of a seed ensemble (:mod:`exo_sim.core.ecn.distill`, targets =
the teachers' mean output, ``w_reg`` = 0). Units: raw features are the 33 ECN inputs (rad,
rad/s, s; :func:`exo_controller.core.features.feature_names`), targets and outputs are
normalized torques (x 50 N*m, in [-1, 1]).

Input scaling: the network is fitted on standardized inputs ((x - mean) / sd; the delay input
is 0-0.15 s while velocities reach 10 rad/s) and :func:`fold_scaler` folds the scaling into the
first linear layer, so the shipped network is the plain
:class:`~exo_controller.core.ecn_torch.EcnMlp` on raw features.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from exo_controller.core.ecn_torch import EcnMlp
from exo_controller.core.features import MAX_TORQUE_NM

#: weight of the torque-magnitude penalty of Eq. 2
W_REG = 0.01


def normalized_target(tau_d_nm: np.ndarray) -> np.ndarray:
    """``clip(tau_d / 50 N*m, -1, 1)`` (paper Eq. 2 target), any shape."""
    return np.clip(np.asarray(tau_d_nm) / MAX_TORQUE_NM, -1.0, 1.0)


def ecn_loss(predicted: torch.Tensor, target: torch.Tensor, w_reg: float = W_REG
             ) -> torch.Tensor:
    """Eq. 2: mean over samples of ``||target - predicted||^2 + w_reg ||predicted||^2``.

    :param predicted: (N, 4) normalized torques. :param target: (N, 4) normalized targets.
    """
    return ((target - predicted) ** 2 + w_reg * predicted ** 2).sum(dim=1).mean()


@dataclass(frozen=True)
class InputScaler:
    """Per-feature standardization ``(x - mean) / sd`` (sd floored at 1e-6); shapes (33,)."""

    mean: np.ndarray
    sd: np.ndarray

    @classmethod
    def fit(cls, features: np.ndarray) -> InputScaler:
        """Mean and sd of (N, 33) features."""
        return cls(features.mean(axis=0), np.maximum(features.std(axis=0), 1e-6))

    def __call__(self, features: np.ndarray) -> np.ndarray:
        return (features - self.mean) / self.sd


def fold_scaler(net: EcnMlp, scaler: InputScaler) -> EcnMlp:
    """Float64 copy of ``net`` (eval mode) that takes raw features: scaling folded into layer 1."""
    out = EcnMlp().double()
    out.load_state_dict({k: v.double() for k, v in net.state_dict().items()})
    first = out.net[0]
    mean = torch.as_tensor(scaler.mean, dtype=torch.float64)
    sd = torch.as_tensor(scaler.sd, dtype=torch.float64)
    with torch.no_grad():
        w = first.weight / sd
        first.bias.copy_(first.bias - w @ mean)
        first.weight.copy_(w)
    return out.eval()


def fit_ecn(net: EcnMlp, x: np.ndarray, y: np.ndarray, *, steps: int, batch_size: int,
            learning_rate: float, w_reg: float, seed: int, input_noise: float = 0.0) -> float:
    """Adam on Eq. 2 (minibatches, fixed seed, cosine-decayed step size); in place.

    ``net`` is switched to float32 and train mode; the same arguments give the same weights.

    :param x: (N, 33) standardized features. :param y: (N, 4) normalized targets.
    :param input_noise: std of Gaussian noise added to every standardized kinematic feature of
        each minibatch (in units of that feature's std; the delay input, column 33, is left
        alone); 0 = none.
    :returns: the loss of Eq. 2 on all of (x, y) after fitting (without noise).
    """
    gen = torch.Generator().manual_seed(seed)
    xt = torch.as_tensor(x, dtype=torch.float32)
    yt = torch.as_tensor(y, dtype=torch.float32)
    net.float().train()
    opt = torch.optim.Adam(net.parameters(), lr=learning_rate)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=steps,
                                                       eta_min=learning_rate * 0.05)
    n = len(xt)
    noise_scale = torch.full((xt.shape[1],), float(input_noise))
    noise_scale[-1] = 0.0
    for _ in range(steps):
        idx = torch.randint(0, n, (min(batch_size, n),), generator=gen)
        xb = xt[idx]
        if input_noise > 0.0:
            xb = xb + noise_scale * torch.randn(xb.shape, generator=gen)
        loss = ecn_loss(net(xb), yt[idx], w_reg)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    return evaluate_loss(net, x, y, w_reg)


def evaluate_loss(net: EcnMlp, x: np.ndarray, y: np.ndarray, w_reg: float) -> float:
    """Eq. 2 loss of ``net`` (eval mode afterwards) on standardized ``x`` and normalized ``y``."""
    net.eval()
    dtype = next(net.parameters()).dtype
    with torch.no_grad():
        pred = net(torch.as_tensor(x, dtype=dtype))
        return float(ecn_loss(pred, torch.as_tensor(y, dtype=dtype), w_reg))
