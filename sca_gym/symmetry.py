"""Is the robot left/right mirror-symmetric enough to reuse networks (paper Sec. V)?

The paper learns six networks and evaluates submodels 5, 6, 7 and 10 through the
networks of 3, 2, 4 and 9 on mirrored features. That is sound only if, for every
posture ``q``, ``d_k(mirror(q)) == d_partner(k)(q)``. :func:`measure_symmetry` measures
the largest violation on random postures with exact mesh distances; the verdict and
the numbers are committed in ``models/<robot>/symmetry.json`` and decide how many
networks are learned.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from .collision_pairs import model_dir
from .mesh_checker import MeshChecker
from .robot import ICub
from .submodels import SUBMODELS

SYMMETRY_FILE = "symmetry.json"
TOLERANCE = 1e-3  # m: the mirror must reproduce every distance to 1 mm


def partner(number: int) -> int:
    """Submodel whose distance equals this one's on the mirrored posture (1 and 8 are
    their own mirror images)."""
    for sm in SUBMODELS:
        if sm.mirror_of == number:
            return sm.number
    sm = SUBMODELS[number - 1]
    return sm.mirror_of or number


def mirror_errors(robot: ICub, postures: np.ndarray, checker: MeshChecker | None = None
                  ) -> np.ndarray:
    """|d_k(mirror(q)) - d_partner(k)(q)| in metres, (N, 10), with exact distances."""
    checker = checker or MeshChecker(robot, cutoff=math.inf)
    d = checker.distances(postures)
    d_mirror = checker.distances(robot.mirror(postures))
    cols = np.array([partner(sm.number) - 1 for sm in SUBMODELS])
    return np.abs(d_mirror - d[:, cols])


def measure_symmetry(robot: ICub, samples: int = 1000, seed: int = 0) -> dict:
    """Report of the mirror errors on ``samples`` uniform postures."""
    err = mirror_errors(robot, robot.sample(samples, seed))
    symmetric = bool(err.max() <= TOLERANCE)
    return {
        "robot_model": robot.model_name,
        "model_hash": robot.model_hash,
        "generated_by": f"sca-gym symmetry --samples {samples} --seed {seed}",
        "tolerance_m": TOLERANCE,
        "symmetric": symmetric,
        "networks": 6 if symmetric else 10,
        "max_error_m": {str(sm.number): float(err[:, i].max())
                        for i, sm in enumerate(SUBMODELS)},
        "p99_error_m": {str(sm.number): float(np.percentile(err[:, i], 99))
                        for i, sm in enumerate(SUBMODELS)},
    }


def load_symmetry(robot: ICub) -> dict:
    """The committed symmetry report of ``robot``."""
    with open(os.path.join(model_dir(robot), SYMMETRY_FILE)) as fh:
        return json.load(fh)
