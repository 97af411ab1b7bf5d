"""Zero-lag hip / knee torque correlation of an ECN on each trial, both legs pooled.

Network delay input 0.025 s (the card's default), masked samples and the 3-sample warm-up left
out (:func:`exo_eval.core.inference.predict_torque_nm`, :func:`exo_eval.core.metrics.pearson`).
Equals the zero-lag torque rows of ``exo-eval evaluate`` for one subject per condition.
"""

from __future__ import annotations

import numpy as np

from exo_eval.core.trial import Trial


def torque_correlations(model, trials: list[Trial]) -> list[tuple[float, float]]:
    """Return (hip r, knee r) of ``model`` on every trial, in order."""
    from exo_eval.core.inference import predict_torque_nm
    from exo_eval.core.metrics import pearson  # pooled over legs: the arrays are flattened
    cells = []
    for trial in trials:
        tau = predict_torque_nm(model, trial)
        ref = np.where(trial.valid, trial.moment_nm_kg, np.nan)
        cells.append((pearson(reference=ref[:, :2], predicted=tau[:, :2]),
                      pearson(reference=ref[:, 2:], predicted=tau[:, 2:])))
    return cells
