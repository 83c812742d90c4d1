"""Shared by this folder's one-off scripts: the benchmark's learned pick-up IK (rows
alone) with a model folder, and how many final postures end in mesh contact."""
import numpy as np

from sca_gym import Boundary, ICub
from sca_gym.benchmarks.ik import methods
from sca_gym.ik import pickup
from sca_gym.ik.solver import DifferentialIK
from sca_gym.mesh_checker import MeshChecker


def learned_ik(folder, iterations=None, strategy=None):
    """robot, boundary, IK and the standing configuration of the benchmark's
    learned-15-rows IK (the rows of eq. 6 alone, as these scripts were run before the IK
    checked its steps) with the 1 cm set ``folder`` (``strategy(boundary)``: another
    collision strategy; ``iterations``: another count)."""
    robot = ICub()
    boundary = Boundary.load(folder, "1cm", robot=robot, backend="native", dtype=np.float32)
    default, its = methods(robot, boundary)["learned-15-rows"]
    ik = DifferentialIK(robot, default if strategy is None else strategy(boundary),
                        solver="daqp", damping=pickup.DAMPING, iterations=iterations or its)
    return robot, boundary, ik, pickup.standing_configuration(robot)


def in_contact(robot, finals):
    """Exact distances (N, 10) of the final postures (N, 29), and the line that counts
    those closer than 1, 5 and 10 mm."""
    d = MeshChecker(robot).distances(np.asarray(finals))
    counts = " ".join(str(int((d.min(axis=1) < t).sum())) for t in (1e-3, 5e-3, 1e-2))
    return d, f"finals with min d < 1 / 5 / 10 mm: {counts}"
