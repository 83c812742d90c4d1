"""One-off prototype: the learned pick-up IK with a second-order correction of the
collision rows. After each step, a row whose Gamma fell below min(Gamma, 0) - TOL and
short of its linear prediction is tightened by the shortfall, and the step is solved
again from the same posture (at most 3 times), so the step keeps its length along the
boundary instead of being halved.

    python docs/results/around/soc_proto.py FOLDER [TOL] [BOXES]
"""
import sys

import numpy as np
from _learned_ik import in_contact, learned_ik

from sca_gym.ik import pickup
from sca_gym.ik.collision import LearnedCollision


class Corrected(LearnedCollision):
    """The learned rows with a right-hand side lowered by ``offset`` (10,)."""

    offset = np.zeros(10)

    def terms(self, ik, joints):
        t = super().terms(ik, joints)
        t.d = t.d - self.offset
        return t


folder = sys.argv[1]
tol = float(sys.argv[2]) if len(sys.argv) > 2 else 0.5
n = int(sys.argv[3]) if len(sys.argv) > 3 else 1000
robot, boundary, ik, q0 = learned_ik(
    folder, iterations=1, strategy=lambda b: Corrected(b, threaded=False, trial_rows=0))
strategy = ik.collision
finals, corrections, d_err = [], 0, []
for box in pickup.sample_boxes(n, 0):
    tasks = pickup.pickup_tasks(robot, q0, box)
    q = q0.copy()
    for _ in range(15):
        g0, grad = boundary.gamma_and_grad(q[7:])
        strategy.offset = np.zeros(10)
        for _ in range(4):
            q_new = ik.solve(q, tasks).q
            g1 = boundary.gamma(q_new[7:])
            predicted = g0 + grad @ (q_new[7:] - q[7:])
            short = np.where(g1 < np.minimum(g0, 0.0) - tol, predicted - g1, 0.0)
            if not (short > 0).any():
                break
            strategy.offset = strategy.offset + np.maximum(short, 0.0)
            corrections += 1
        q = q_new
    finals.append(q[7:])
    d_err.append(pickup.hand_error(ik.errors(q, tasks)))
print(folder, f"tol {tol}:", in_contact(robot, finals)[1],
      f"| corrections {corrections} | d {100 * np.mean(d_err):.2f} cm", flush=True)
