"""``make demo``: the robot, its submodels and the exact mesh checker at work."""

from __future__ import annotations

import time

import numpy as np

from .labels import LABEL_COLLIDED, LABEL_NAMES, classify
from .mesh_checker import MeshChecker
from .postures import posture
from .robot import ICub
from .submodels import SUBMODELS


def run_demo(robot: ICub) -> int:
    print(robot.summary())
    t0 = time.perf_counter()
    checker = MeshChecker(robot)
    print(f"\nMeshChecker: {len(checker.scene.links)} links, "
          f"{sum(checker.scene.n_triangles.values()):,} triangles, "
          f"{sum(len(p) for p in checker.pairs.values())} checked pairs "
          f"(built in {time.perf_counter() - t0:.1f} s)")
    for name in ("zero", "home", "hands_crossed"):
        q = posture(name, robot)
        t = time.perf_counter()
        d, pairs = checker.query(q)
        dt = (time.perf_counter() - t) * 1e3
        labels = classify(d)  # d is exact below the 5 cm cutoff: the labels are exact
        collided = (labels == LABEL_COLLIDED).any()
        print(f"\nposture '{name}': {'COLLIDED' if collided else 'free'}"
              f"  ({dt:.1f} ms for ten submodel distances)")
        for sm, dist, pair, label in zip(SUBMODELS, d, pairs, labels, strict=True):
            exact = "" if dist < checker.cutoff else " (lower bound)"
            print(f"  SM{sm.number:<2} {sm.description():<45} {dist * 100:6.2f} cm"
                  f"{exact:<14} {LABEL_NAMES[label]:<9} {pair[0]} - {pair[1]}")
    q = robot.sample(50, np.random.default_rng(0))
    t = time.perf_counter()
    hits = checker.in_collision(q)
    dt = (time.perf_counter() - t) / len(q) * 1e3
    print(f"\n50 uniform random postures: {int(hits.sum())} collided, "
          f"{dt:.1f} ms per whole-body label")
    return 0
