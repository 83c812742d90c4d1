"""One-off: at the learned IK's final postures in contact, is it a hole of the network
(Gamma >= 0) or an overshoot of the linearised step (Gamma < 0)?

    python docs/results/around/contacts.py FOLDER [SEED]
"""
import sys

import numpy as np

from sca_gym import Boundary, ICub
from sca_gym.benchmarks.ik import methods
from sca_gym.ik import pickup
from sca_gym.ik.solver import DifferentialIK
from sca_gym.mesh_checker import MeshChecker

folder, seed = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 0
robot = ICub()
q0 = pickup.standing_configuration(robot)
boundary = Boundary.load(folder, "1cm", robot=robot, backend="native", dtype=np.float32)
strategy, iterations = methods(robot, boundary)["learned-15"]
ik = DifferentialIK(robot, strategy, solver="daqp", damping=pickup.DAMPING,
                    iterations=iterations)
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
