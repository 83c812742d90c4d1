"""One-off prototype: the learned pick-up IK that checks each step and, where some
Gamma_i fell short of what its row promised, adds that submodel's row linearised at the
trial posture (where Gamma is read, not extrapolated) and solves the step again from the
same posture (at most ROUNDS times, default 3). The row at q promised Gamma_i >= L_i =
min(Gamma_i - d_i, 0) to first order; the added row asks Gamma_i(q1) + grad Gamma_i(q1)
(dq' - dq) >= L_i. This became LearnedCollision's check (sca_gym/ik/collision.py).

    python docs/results/around/trial_rows_proto.py FOLDER [TOL] [BOXES] [ROUNDS]
"""
import sys

import numpy as np
from _learned_ik import in_contact, learned_ik

from sca_gym.constraints import FLOOR
from sca_gym.ik import pickup
from sca_gym.ik.collision import LearnedCollision


class WithTrialRows(LearnedCollision):
    """The learned rows plus ``extra`` rows (C (k, 35), d (k,))."""

    extra = (np.zeros((0, 35)), np.zeros(0))

    def terms(self, ik, joints):
        t = super().terms(ik, joints)
        t.C, t.d = np.vstack([t.C, self.extra[0]]), np.concatenate([t.d, self.extra[1]])
        return t


folder = sys.argv[1]
tol = float(sys.argv[2]) if len(sys.argv) > 2 else 0.5
n = int(sys.argv[3]) if len(sys.argv) > 3 else 1000
rounds = int(sys.argv[4]) if len(sys.argv) > 4 else 3
robot, boundary, ik, q0 = learned_ik(
    folder, iterations=1, strategy=lambda b: WithTrialRows(b, threaded=False, trial_rows=0))
strategy = ik.collision
finals, added, d_err = [], 0, []
for box in pickup.sample_boxes(n, 0):
    tasks = pickup.pickup_tasks(robot, q0, box)
    q = q0.copy()
    for _ in range(15):
        g0 = boundary.gamma(q[7:]).astype(float)
        promised = np.minimum(g0 - np.log(np.maximum(g0 + 1, np.exp(FLOOR))), 0.0)
        C, d = np.zeros((0, 35)), np.zeros(0)
        strategy.extra = (C, d)
        for _ in range(rounds + 1):
            q_new = ik.solve(q, tasks).q
            g1, grad1 = (a.astype(float) for a in boundary.gamma_and_grad(q_new[7:]))
            bad = np.flatnonzero(g1 < promised - tol)
            if not len(bad):
                break
            dq = q_new[7:] - q[7:]
            rows = np.zeros((len(bad), 35))
            rows[:, 6:] = -grad1[bad]
            C = np.vstack([C, rows])
            d = np.concatenate([d, g1[bad] - grad1[bad] @ dq - promised[bad]])
            strategy.extra = (C, d)
            added += len(bad)
        q = q_new
    finals.append(q[7:])
    d_err.append(pickup.hand_error(ik.errors(q, tasks)))
print(folder, f"tol {tol}:", in_contact(robot, finals)[1],
      f"| trial rows {added} | d {100 * np.mean(d_err):.2f} cm", flush=True)
if len(sys.argv) > 5:  # which finals touch: their exact distances and Gamma, per submodel
    dist, _ = in_contact(robot, finals)
    for i in np.flatnonzero(dist.min(axis=1) < 1e-3):
        print(f"box {i}: d (mm)", np.round(1e3 * dist[i]).astype(int).tolist(),
              "Gamma", np.round(boundary.gamma(finals[i]), 1).tolist())
