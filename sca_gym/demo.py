"""``make demo``: the shipped boundary functions Gamma against the exact mesh checker,
then the main job: the pick-up IK benchmark (paper Table III) on 50 boxes."""

from __future__ import annotations

import time

import numpy as np

from .boundary import Boundary
from .labels import LABEL_COLLIDED, LABEL_NAMES, classify
from .mesh_checker import MeshChecker
from .postures import posture
from .robot import ICub
from .submodels import SUBMODELS


def run_demo(robot: ICub, trials: int = 50, out: str = "demo_output") -> int:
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
    boundary = Boundary.load(robot=robot)
    print(f"\nlearned Gamma: {boundary.folder} (collided below {boundary.margin * 100:g} cm)")
    print(f"{'posture':<15}" + "".join(f"{'SM' + str(k):>8}" for k in boundary.submodels))
    for name in ("zero", "home", "hands_crossed"):
        q = posture(name, robot)
        g = boundary.gamma(q)
        d = checker.distances(q)
        print(f"{name:<15}" + "".join(f"{v:>8.2f}" for v in g) + "   Gamma")
        print(f"{'':<15}" + "".join(f"{100 * v:>8.2f}" for v in d) + "   mesh distance [cm]")
    q = robot.sample(50, np.random.default_rng(0))
    t = time.perf_counter()
    truth = checker.labels(q, collided=boundary.margin) == LABEL_COLLIDED
    dt_mesh = (time.perf_counter() - t) / len(q)
    compiled = Boundary.load(robot=robot, backend="native", dtype=np.float32)
    q32 = q.astype(np.float32)
    compiled.gamma_and_grad(q32[0])  # compile (or load numba's cache) outside the timing
    t = time.perf_counter()
    for x in q32:
        compiled.gamma_and_grad(x)
    dt_nn = (time.perf_counter() - t) / len(q)
    learned = boundary.gamma(q) < 0
    print(f"\n50 uniform random postures: {int(truth.any(1).sum())} collided (mesh), "
          f"{int(learned.any(1).sum())} by Gamma; per-submodel labels agree on "
          f"{100 * np.mean(truth == learned):.1f} %")
    print(f"whole-body label: mesh cascade {dt_mesh * 1e3:.2f} ms, Gamma + gradient of all "
          f"ten submodels {dt_nn * 1e6:.1f} us (compiled float32 kernel, "
          f"{dt_mesh / dt_nn:.0f}x faster)")

    from .benchmarks.ik import run

    print(f"\nPick-up IK (paper Table III), {trials} boxes; results in {out}/")
    run(robot, trials=trials, timing_trials=min(trials, 20), out=f"{out}/ik.json",
        plot=f"{out}/ik.png", pictures=out, progress=False)
    return 0
