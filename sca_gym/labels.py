"""The paper's labelling of postures by minimum link distance (Section IV-A).

A posture is *collided* when the minimum distance over a submodel's checked link pairs
is below :data:`COLLIDED` (1 cm), *near* when it is below :data:`NEAR` (5 cm), and
*free* otherwise. The classes use the paper's convention for Gamma: collided is the
negative class.
"""

from __future__ import annotations

import numpy as np

COLLIDED = 0.01  #: m; below this a posture counts as self-collided
NEAR = 0.05  #: m; the "free but near the boundary" band ends here

LABEL_COLLIDED, LABEL_NEAR, LABEL_FREE = 0, 1, 2
LABEL_NAMES = ("collided", "near", "free")


def classify(distance: np.ndarray | float, collided: float = COLLIDED,
             near: float = NEAR) -> np.ndarray:
    """Label codes (0 collided, 1 near, 2 free) of minimum distances in metres;
    ValueError unless ``0 < collided <= near``, both finite."""
    if not (0 < collided <= near < np.inf):
        raise ValueError(f"label thresholds must satisfy 0 < collided <= near (m, finite), "
                         f"got collided={collided!r}, near={near!r}")
    d = np.asarray(distance)
    return np.where(d < collided, LABEL_COLLIDED,
                    np.where(d < near, LABEL_NEAR, LABEL_FREE)).astype(np.int8)
