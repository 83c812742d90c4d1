"""One-off: the learned pick-up IK's paths with a model folder, on boxes of a seed.

    python docs/results/around/learned_paths.py FOLDER BOXES SEED OUT.npy
"""
import sys

import numpy as np

from sca_gym import Boundary, ICub
from sca_gym.benchmarks.ik import methods
from sca_gym.ik import pickup
from sca_gym.ik.solver import DifferentialIK
from sca_gym.mesh_checker import MeshChecker

folder, n, seed, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
robot = ICub()
q0 = pickup.standing_configuration(robot)
boundary = Boundary.load(folder, "1cm", robot=robot, backend="native", dtype=np.float32)
strategy, iterations = methods(robot, boundary)["learned-15"]
ik = DifferentialIK(robot, strategy, solver="daqp", damping=pickup.DAMPING,
                    iterations=iterations)
paths = [ik.solve(q0, pickup.pickup_tasks(robot, q0, box), path=True).path[1:, 7:]
         for box in pickup.sample_boxes(n, seed)]
finals = np.array([p[-1] for p in paths])
d = MeshChecker(robot).distances(finals)
print(folder, "finals with min d < 1 / 5 / 10 mm:",
      *(int((d.min(axis=1) < t).sum()) for t in (1e-3, 5e-3, 1e-2)),
      "| submodel 2 < 10 mm:", int((d[:, 1] < 1e-2).sum()), "6:", int((d[:, 5] < 1e-2).sum()))
q = np.concatenate(paths)
np.save(out, np.concatenate([q, robot.mirror(q)]))
print("wrote", out, 2 * len(q))
