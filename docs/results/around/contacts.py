"""One-off: at the learned IK's final postures in contact, is it a hole of the network
(Gamma >= 0) or an overshoot of the linearised step (Gamma < 0)?

    python docs/results/around/contacts.py FOLDER [SEED]
"""
import sys

from _learned_ik import learned_ik

from sca_gym.ik import pickup
from sca_gym.mesh_checker import MeshChecker

folder, seed = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 0
robot, boundary, ik, q0 = learned_ik(folder)
checker = MeshChecker(robot)
for i, box in enumerate(pickup.sample_boxes(1000, seed)):
    path = ik.solve(q0, pickup.pickup_tasks(robot, q0, box), path=True).path[:, 7:]
    d_final = checker.distances(path[-1:])[0]
    if d_final.min() >= 1e-3:
        continue
    d = checker.distances(path)[:, 1]
    g = boundary.gamma(path)[:, 1]
    print(f"box {i}: submodel 2 along the path, d (mm) / Gamma:",
          " ".join(f"{1e3 * a:.0f}/{b:.1f}" for a, b in zip(d, g, strict=True)))
