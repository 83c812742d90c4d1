"""One-off: the learned pick-up IK's paths with a model folder, on boxes of a seed.

    python docs/results/around/learned_paths.py FOLDER BOXES SEED OUT.npy
"""
import sys

import numpy as np
from _learned_ik import in_contact, learned_ik

from sca_gym.ik import pickup

folder, n, seed, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
robot, boundary, ik, q0 = learned_ik(folder)
paths = [ik.solve(q0, pickup.pickup_tasks(robot, q0, box), path=True).path[1:, 7:]
         for box in pickup.sample_boxes(n, seed)]
d, line = in_contact(robot, [p[-1] for p in paths])
print(folder, line, "| submodel 2 < 10 mm:", int((d[:, 1] < 1e-2).sum()),
      "6:", int((d[:, 5] < 1e-2).sum()))
q = np.concatenate(paths)
np.save(out, np.concatenate([q, robot.mirror(q)]))
print("wrote", out, 2 * len(q))
