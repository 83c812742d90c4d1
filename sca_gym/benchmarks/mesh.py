"""``sca-gym bench mesh``: cost of exact mesh labels, brute force against the cascade.

Both checkers label the same uniform random postures in the same process; the
benchmark prints medians, the speed-up, and whether the labels are identical.
"""

from __future__ import annotations

import platform

import numpy as np

from ..io import write_json
from ..mesh_checker import MeshChecker
from ..robot import ICub
from ..submodels import SUBMODELS
from .timing import per_posture


def run(robot: ICub, postures: int = 200, seed: int = 0, out: str | None = None) -> int:
    q = robot.sample(postures, np.random.default_rng(seed))
    brute = MeshChecker(robot, cascade=False)
    cascade = MeshChecker(robot)
    labels_b, t_b = per_posture(brute.labels, q, "brute force, whole body")
    labels_c, t_c = per_posture(cascade.labels, q, "cascade, whole body")
    _, t_d = per_posture(cascade.distances, q, "cascade distances, whole body")
    per_sm = {}
    for sm in SUBMODELS:
        _, tb = per_posture(lambda x, k=sm.number: brute.labels(x, [k]),
                            q[: max(20, postures // 5)], f"brute force, SM{sm.number}")
        _, tc = per_posture(lambda x, k=sm.number: cascade.labels(x, [k]), q,
                            f"cascade, SM{sm.number}")
        per_sm[sm.number] = (tb, tc)
    agree = bool(np.array_equal(labels_b, labels_c))

    print(f"MeshChecker labels on {postures} uniform postures (seed {seed}), one core, "
          f"{platform.processor() or platform.machine()}")
    print(f"{'':<22}{'brute force [ms]':>18}{'cascade [ms]':>15}{'speed-up':>10}")
    print(f"{'whole body label':<22}{np.median(t_b) * 1e3:>18.2f}{np.median(t_c) * 1e3:>15.3f}"
          f"{np.median(t_b) / np.median(t_c):>9.0f}x")
    print(f"{'whole body distances':<22}{'':>18}{np.median(t_d) * 1e3:>15.3f}")
    for k, (tb, tc) in per_sm.items():
        print(f"{f'submodel {k} label':<22}{np.median(tb) * 1e3:>18.2f}"
              f"{np.median(tc) * 1e3:>15.3f}{np.median(tb) / np.median(tc):>9.0f}x")
    print(f"labels identical to brute force on all {postures} postures: {agree}")
    if out:
        write_json({
            "postures": postures, "seed": seed, "labels_identical": agree,
            "median_ms": {
                "whole_body_label": {"brute": np.median(t_b) * 1e3,
                                     "cascade": np.median(t_c) * 1e3},
                "whole_body_distances_cascade": np.median(t_d) * 1e3,
                **{f"submodel_{k}_label": {"brute": np.median(tb) * 1e3,
                                           "cascade": np.median(tc) * 1e3}
                   for k, (tb, tc) in per_sm.items()},
            },
        }, out)
    return 0 if agree else 1
