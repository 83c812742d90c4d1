"""One-off: the benchmark's learned pick-up IK with and without the check of each step
(LearnedCollision's trial_rows 3 and 0), with the shipped 1 cm set or ``--models FOLDER``
(promise.txt: the set whose network of 2 was on 1.2M records + 400k, results/around/set-b2).

    python docs/results/ik-checked/promise.py [--models FOLDER] [BOXES] [TOLERANCE ...]

Per IK: the steps after which some Gamma_i fell below its row's promise L_i = min(Gamma_i
- d_i, 0) by more than the tolerance, the finals closer than 1 / 5 / 10 mm by the exact
meshes, the hand error d, the steps solved again, and which submodels asked for it.
Boxes of the benchmark (seed 0).
"""
import collections
import sys

import numpy as np

from sca_gym import Boundary, ICub
from sca_gym.ik import DifferentialIK, LearnedCollision, pickup
from sca_gym.mesh_checker import MeshChecker

args = sys.argv[1:]
folder = None
if args[:1] == ["--models"]:
    folder, args = args[1], args[2:]
n = int(args[0]) if args else 300
tolerances = [float(t) for t in args[1:]] or [0.5]
robot = ICub()
boundary = Boundary.load(folder, robot=robot) if folder else Boundary.load(robot=robot)
checker = MeshChecker(robot)
q0 = pickup.standing_configuration(robot)
boxes = pickup.sample_boxes(n, 0)


class Counted(LearnedCollision):
    """The learned strategy, counting the submodels whose rows a check adds."""

    asked = collections.Counter()

    def correct(self, joints, trial, round_):
        out = super().correct(joints, trial, round_)
        if out is not None:
            self.asked.update((np.flatnonzero(self._last[3] < self._step[0]) + 1).tolist())
        return out


for rounds, tol in [(0, 0.5)] + [(3, t) for t in tolerances]:
    strategy = Counted(boundary, trial_rows=rounds, tolerance=tol)
    strategy.asked = collections.Counter()
    ik = DifferentialIK(robot, strategy, solver="daqp", damping=pickup.DAMPING)
    broken, steps, finals, d = 0, 0, [], []
    for box in boxes:
        r = ik.solve(q0, pickup.pickup_tasks(robot, q0, box), path=True)
        g = boundary.gamma(r.path[:, 7:]).astype(float)
        rhs = np.log(np.maximum(g[:-1] + 1.0, np.exp(-1.0)))
        broken += int((g[1:] < np.minimum(g[:-1] - rhs, 0.0) - tol).any(axis=1).sum())
        steps += len(g) - 1
        finals.append(r.joints)
        d.append(pickup.hand_error(r.errors))
    closest = checker.distances(np.array(finals)).min(axis=1)
    print(f"trial_rows {rounds} tolerance {tol}: {broken} of {steps} steps break the promise "
          f"by more than {tol}; finals closer than 1 / 5 / 10 mm: "
          + " ".join(str(int((closest < t).sum())) for t in (1e-3, 5e-3, 1e-2))
          + f"; d {100 * np.mean(d):.2f} cm; steps solved again {strategy.corrections}"
          + (f", rows asked by submodel {dict(sorted(strategy.asked.items()))}"
             if rounds else ""), flush=True)
