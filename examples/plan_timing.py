"""Learned RRTConnect on the committed planning queries, as a user calls it: OMPL's
solve and simplification times of ``plan()`` (3 runs per query after one warm-up),
medians per preset; and the time of one certified motion check.

    python examples/plan_timing.py [--models FOLDER ...]

With several model folders, each is timed in turn on the same queries (the shipped
1 cm set by default).

The solve plus simplification targets are <= 60 ms on the arms queries and <= 150 ms
whole-body.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from ompl import util as ou
from sca_gym.planners import JointSpaceProblem, LearnedValidity, plan
from sca_gym.planners.queries import load_queries

from sca_gym import Boundary, ICub
from sca_gym.postures import posture


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--models", nargs="+", default=[None], metavar="FOLDER",
                        help="model folders (default: the shipped 1 cm set)")
    for folder in parser.parse_args().models:
        if folder is not None:
            print(folder)
        time_plans(folder)


def time_plans(folder: str | None) -> None:
    ou.setLogLevel(ou.LOG_WARN)
    robot = ICub()
    boundary = Boundary.load(folder or "icub_v2_5", robot=robot, backend="native")
    arms = JointSpaceProblem(robot, "arms")
    learned = LearnedValidity(arms, boundary)
    x = arms.reduce(posture("home", robot))
    before = learned.certifier.gamma_evaluations
    start = time.perf_counter()
    for _ in range(2000):
        learned.segment_valid(x, x + 0.01)
    seconds = (time.perf_counter() - start) / 2000
    pieces = (learned.certifier.gamma_evaluations - before) / 2000
    print(f"one certified segment from home ({pieces:g} certificate evaluations, seven "
          f"submodels): {seconds * 1e6:.1f} us")
    times: dict[str, list] = {}
    for query in load_queries()["queries"]:
        problem = JointSpaceProblem(robot, query["preset"])
        validity = LearnedValidity(problem, boundary)
        a, b = np.array(query["start"]), np.array(query["goal"])
        plan(problem, a, b, validity, time_limit=5.0)  # warm-up
        for _ in range(3):
            r = plan(problem, a, b, validity, time_limit=5.0)
            times.setdefault(query["preset"], []).append((r.solve_time,
                                                          r.simplification_time))
    for preset, rows in times.items():
        t = 1e3 * np.array(rows)
        print(f"{preset:<11} solve {np.median(t[:, 0]):6.1f} ms  simplification "
              f"{np.median(t[:, 1]):6.1f} ms  solve + simplification "
              f"{np.median(t.sum(axis=1)):6.1f} ms  ({len(t)} runs)")


if __name__ == "__main__":
    main()
