"""Whole-body differential IK with learned self-collision constraints (paper Section V).

Example::

    from sca_gym import Boundary, ICub
    from sca_gym.ik import DifferentialIK, LearnedCollision, pickup

    robot = ICub()
    ik = DifferentialIK(robot, LearnedCollision(Boundary.load()), solver="daqp")
    q0 = pickup.standing_configuration(robot)
    result = ik.solve(q0, pickup.pickup_tasks(robot, q0, box=[0.15, -0.1, 0.1]))

``LearnedCollision`` checks each step at the posture it reaches and solves it again
with rows linearised there where Gamma fell short of its row's promise;
``LearnedCollision(boundary, trial_rows=0)`` is the paper's rows alone.
"""

from ..constraints import collision_rows
from . import pickup
from .collision import (
                        CollisionStrategy,
                        CollisionTerms,
                        LearnedCollision,
                        NoCollision,
                        RepulsionCollision,
)
from .solver import DifferentialIK, IKResult
from .tasks import HARD, Task, com_task, orientation_task, position_task

__all__ = [
    "HARD", "CollisionStrategy", "CollisionTerms", "DifferentialIK", "IKResult",
    "LearnedCollision", "NoCollision", "RepulsionCollision", "Task", "collision_rows",
    "com_task", "orientation_task", "pickup", "position_task",
]
