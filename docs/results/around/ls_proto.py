"""One-off prototype: the learned pick-up IK with a backtracking step (halve a step that
takes some Gamma below min(Gamma, 0) - TOL), counting final contacts.

    python docs/results/around/ls_proto.py FOLDER [TOL] [BOXES]
"""
import sys

import numpy as np
from _learned_ik import in_contact, learned_ik

from sca_gym.ik import pickup

folder = sys.argv[1]
tol = float(sys.argv[2]) if len(sys.argv) > 2 else 0.5
n = int(sys.argv[3]) if len(sys.argv) > 3 else 1000
robot, boundary, ik, q0 = learned_ik(folder, iterations=1)
finals, halvings, d_err = [], 0, []
for box in pickup.sample_boxes(n, 0):
    tasks = pickup.pickup_tasks(robot, q0, box)
    q = q0.copy()
    for _ in range(15):
        q_new = ik.solve(q, tasks).q
        g0 = boundary.gamma(q[7:])
        floor = np.minimum(g0, 0.0) - tol
        for _ in range(6):
            if (boundary.gamma(q_new[7:]) >= floor).all():
                break
            q_new = 0.5 * (q + q_new)
            q_new[3:7] /= np.linalg.norm(q_new[3:7])
            halvings += 1
        q = q_new
    finals.append(q[7:])
    d_err.append(pickup.hand_error(ik.errors(q, tasks)))
print(folder, f"tol {tol}:", in_contact(robot, finals)[1],
      f"| halvings {halvings} | d {100 * np.mean(d_err):.2f} cm")
