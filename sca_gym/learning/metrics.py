"""Classification metrics of a boundary function, in the paper's convention (eq. 3).

The *negative* class is collided, the *positive* class is free; a posture is
predicted free when Gamma > 0. Confusion-matrix entries are shares of the test set
(as in Tables IV-VI), so TN + TP + FN + FP = 1:

    TNR = TN / (TN + FP),   TPR = TP / (TP + FN),   accuracy = TN + TP.

``false_free_rate`` = FP / (TN + FP) = 1 - TNR: the share of collided postures called
free, the safety-critical error.
"""

from __future__ import annotations

import numpy as np


def confusion(collided: np.ndarray, gamma: np.ndarray) -> dict[str, float]:
    """Metrics of predictions ``gamma`` (> 0: free) against truth ``collided`` (bool)."""
    collided = np.asarray(collided, dtype=bool)
    free_pred = np.asarray(gamma) > 0
    if collided.shape != free_pred.shape or collided.ndim != 1:
        raise ValueError(f"truth {collided.shape} and predictions {free_pred.shape} must be "
                         f"equal-length vectors")
    n = collided.size
    if n == 0:
        raise ValueError("no samples to evaluate")
    tn = np.sum(collided & ~free_pred) / n
    fp = np.sum(collided & free_pred) / n
    tp = np.sum(~collided & free_pred) / n
    fn = np.sum(~collided & ~free_pred) / n
    nan = float("nan")
    tnr = tn / (tn + fp) if tn + fp else nan
    tpr = tp / (tp + fn) if tp + fn else nan
    return {"samples": int(n), "accuracy": float(tn + tp), "TPR": float(tpr),
            "TNR": float(tnr), "TN": float(tn), "TP": float(tp), "FN": float(fn),
            "FP": float(fp), "false_free_rate": float(1 - tnr) if tn + fp else nan}
