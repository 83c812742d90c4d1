"""One-off: how close the learned pick-up IK ends to the body, per model folder.

    python docs/results/models-2m4/ik_finals.py [--checked] FOLDER [FOLDER ...]

Runs the benchmark's learned-15-rows IK (the rows of eq. 6 alone; with --checked its
learned-15, each step checked) (sca-gym bench ik: 1000 boxes, seed 0) with each 1 cm
folder and counts the final postures closer than 1, 5 and 10 mm by the exact meshes,
those where submodel 2 (left arm vs left leg) and 6 are closer than 1 cm, and those with
some Gamma below 0.
"""
import sys

import numpy as np

from sca_gym import Boundary, ICub
from sca_gym.benchmarks.ik import methods
from sca_gym.ik import pickup
from sca_gym.ik.solver import DifferentialIK
from sca_gym.mesh_checker import MeshChecker

robot = ICub()
checker = MeshChecker(robot)
q0 = pickup.standing_configuration(robot)
boxes = pickup.sample_boxes(1000, 0, pickup.BOX_RANGE)
method = "learned-15" if "--checked" in sys.argv else "learned-15-rows"
for folder in [a for a in sys.argv[1:] if a != "--checked"]:
    boundary = Boundary.load(folder, "1cm", robot=robot, backend="native", dtype=np.float32)
    strategy, iterations = methods(robot, boundary)[method]
    ik = DifferentialIK(robot, strategy, solver="daqp", damping=pickup.DAMPING,
                        iterations=iterations)
    finals = np.array([ik.solve(q0, pickup.pickup_tasks(robot, q0, box)).joints
                       for box in boxes])
    d, gamma = checker.distances(finals), boundary.gamma(finals)
    closest = d.min(axis=1)
    print(folder, "min d < 1mm / 5mm / 10mm:",
          *(int((closest < t).sum()) for t in (1e-3, 5e-3, 1e-2)),
          "| sm2 d<10mm", int((d[:, 1] < 1e-2).sum()), "sm6", int((d[:, 5] < 1e-2).sum()),
          "| finals with min gamma<0", int((gamma.min(axis=1) < 0).sum()), flush=True)
