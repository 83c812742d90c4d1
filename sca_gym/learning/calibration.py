"""Calibrating Gamma's zero to a true-negative rate (the safe side of the boundary).

A network's decision is Gamma(q) > 0: free. Its true-negative rate (TNR, the share of
collided postures called collided, :mod:`sca_gym.learning.metrics`) is what a safety
filter relies on, and the arm networks' is below the paper's (0.976-0.981 against
0.995 in Table VI). Moving the zero to an offset b >= 0,

    Gamma'(q) = Gamma(q) - b,

calls more postures collided: TNR(b) = P(Gamma <= b | collided) grows with b, and the
true-positive rate falls. The offset is the smallest b >= 0 at which the *validation*
records reach the target TNR (their collided Gammas' order statistic), folded into the
free output's bias, so the network, its packing and every kernel carry it unchanged.
The held-out sets stay unseen.
"""

from __future__ import annotations

import math

import numpy as np

from .metrics import confusion
from .network import FREE_OUTPUT, Network


def tnr_offset(gamma_collided: np.ndarray, tnr: float) -> float:
    """The smallest b >= 0 with mean(gamma_collided <= b) >= ``tnr`` (0 if already)."""
    g = np.sort(np.asarray(gamma_collided, dtype=np.float64))
    if not 0 < tnr <= 1:
        raise ValueError(f"a true-negative rate is in (0, 1], not {tnr}")
    if g.size == 0:
        raise ValueError("no collided records to calibrate the TNR on")
    return max(0.0, float(g[math.ceil(tnr * g.size) - 1]))


def shift_zero(network: Network, b: float) -> None:
    """Gamma' = Gamma - b (in place), folded into the free output's bias; the next
    float above b, so that Gamma = b itself lands on the collided side."""
    network.biases[-1][FREE_OUTPUT] -= np.nextafter(b, np.inf) if b > 0 else 0.0


def calibrate_tnr(network: Network, x: np.ndarray, collided: np.ndarray,
                  tnr: float) -> dict:
    """Shift ``network``'s zero (in place) so that records ``x`` (N, dim), labels
    ``collided`` (N,), reach TNR >= ``tnr``. Returns the record: the target, the offset
    b (Gamma units) and the records' accuracy / TPR / TNR before and after."""
    collided = np.asarray(collided, dtype=bool)
    gamma = network.gamma(x)
    b = tnr_offset(gamma[collided], tnr)
    shift_zero(network, b)
    before, after = confusion(collided, gamma), confusion(collided, network.gamma(x))
    keys = ("accuracy", "TPR", "TNR")
    return {"tnr": tnr, "offset": b, "records": int(len(x)),
            "before": {k: before[k] for k in keys}, "after": {k: after[k] for k in keys}}
