"""The paper's pick-up scenario (Section VI, Table III): standing iCub, box on the ground.

World frame ("ground frame"): origin on the ground midway between the soles, x forward,
y to the robot's left, z up. The iCub's root link faces x-backward, so the standing
base is turned by 180 deg about z.

A box centre is drawn uniformly in :data:`BOX_RANGE` (the paper's area unless changed);
the hand targets are the box centre +/- :data:`HAND_OFFSET` in y, with the hands
pointing down (soft). Feet stay where they stand (hard), the CoM x-y stays over the
mid-feet point (hard) and its height is pulled softly to :data:`COM_HEIGHT`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..postures import posture
from ..robot import ICub
from .tasks import HARD, Task, com_task, orientation_task, position_task

#: Half extents of the drawn box (m): as wide as the hands' targets are apart (+/- 0.1 m in y)
BOX_HALF_EXTENTS = (0.05, 0.1, 0.05)
#: Box centre range in the ground frame, (low, high) per axis, metres: the paper's.
BOX_RANGE = ((0.05, 0.25), (-0.25, 0.0), (0.0, 0.2))
HAND_OFFSET = 0.1
COM_HEIGHT = 0.53
#: Task weights of the paper's benchmark (hard = equality).
WEIGHTS = {"hand_position": 1.0, "hand_orientation": 1e-5, "feet": HARD,
           "com_xy": HARD, "com_z": 0.01, "trunk_orientation": 0.01}
#: The benchmark's damping R = DAMPING * I. The paper's code used 0.05; on our model that
#: leaves the no-SCA IK at d = 7.9 cm after 15 iterations (the paper: 6.56 cm) and both
#: methods short of convergence. 0.02 gives 7.0 cm (README: the sweep over R).
DAMPING = 0.02
HANDS = ("l_hand", "r_hand")
FEET = ("l_sole", "r_sole")
TRUNK = ("root_link", "chest")


def standing_configuration(robot: ICub) -> np.ndarray:
    """The fixed initial posture (36,): "home" arms, straight legs, soles flat on the
    ground, mid-feet at the origin, facing +x."""
    joints = posture("home", robot)
    kin = robot.floating
    turn = pin.Quaternion(pin.utils.rpyToMatrix(0.0, 0.0, np.pi))
    quat = np.array([turn.x, turn.y, turn.z, turn.w])
    q = np.concatenate([[0.0, 0.0, 0.0], quat, joints])
    mid = np.mean([kin.frame_pose(q, f)[:3, 3] for f in FEET], axis=0)
    q[:3] -= mid
    return q


def sample_boxes(n: int, seed: int = 0, box_range=BOX_RANGE) -> np.ndarray:
    """``n`` box centres (n, 3) drawn uniformly in ``box_range``, seeded."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array(box_range, dtype=float).T
    return lo + rng.random((n, 3)) * (hi - lo)


def hand_targets(box: np.ndarray) -> dict[str, np.ndarray]:
    """Left and right hand targets at the box sides (m)."""
    box = np.asarray(box, dtype=float)
    return {"l_hand": box + [0.0, HAND_OFFSET, 0.0], "r_hand": box - [0.0, HAND_OFFSET, 0.0]}


def pickup_tasks(robot: ICub, q0: np.ndarray, box: np.ndarray,
                 weights: dict | None = None) -> list[Task]:
    """The benchmark's task list for one box, from the standing configuration ``q0``."""
    w = {**WEIGHTS, **(weights or {})}
    kin = robot.floating
    tasks: list[Task] = []
    # "Pointing down": the hands' orientation when the arms hang straight down (all arm
    # joints at their zero posture), base as in q0.
    hanging = np.concatenate([q0[:7], robot.zero()])
    for hand, target in hand_targets(box).items():
        tasks.append(position_task(hand, target, w["hand_position"]))
        tasks.append(orientation_task(hand, kin.frame_pose(hanging, hand)[:3, :3],
                                      w["hand_orientation"]))
    for foot in FEET:
        pose = kin.frame_pose(q0, foot)
        tasks.append(position_task(foot, pose[:3, 3], w["feet"]))
        tasks.append(orientation_task(foot, pose[:3, :3], w["feet"]))
    mid = np.mean([kin.frame_pose(q0, f)[:3, 3] for f in FEET], axis=0)
    tasks.append(com_task([mid[0], mid[1], mid[2] + COM_HEIGHT],
                          [w["com_xy"], w["com_xy"], w["com_z"]]))
    for link in TRUNK:
        tasks.append(orientation_task(link, kin.frame_pose(q0, link)[:3, :3],
                                      w["trunk_orientation"]))
    return tasks


def hand_error(errors: dict[str, float]) -> float:
    """The paper's d = (|e_left| + |e_right|) / 2 from an :class:`IKResult`'s errors (m)."""
    return 0.5 * (errors["l_hand_position"] + errors["r_hand_position"])


def pickup_postures(robot: ICub, boxes: np.ndarray, iterations: int = 15,
                    damping: float = DAMPING, mirror: bool = False) -> np.ndarray:
    """Every iterate of the plain IK (no self-collision handling) from the standing
    configuration towards each box of ``boxes`` (n, 3): the joint postures (m, 29), in
    radians, where the pick-up task takes the arms, collided ones included; with
    ``mirror``, followed by their mirror images (2m, 29).

    They are anchors for a dataset drawn where the task goes
    (:mod:`sca_gym.dataset.anchors`). The plain IK needs no network, so the anchors do
    not depend on the models they are to improve."""
    from .solver import DifferentialIK

    ik = DifferentialIK(robot, solver="daqp", damping=damping, iterations=iterations)
    q0 = standing_configuration(robot)
    paths = [ik.solve(q0, pickup_tasks(robot, q0, box), path=True).path[1:, 7:]
             for box in np.asarray(boxes, dtype=float).reshape(-1, 3)]
    q = np.concatenate(paths)
    return np.concatenate([q, robot.mirror(q)]) if mirror else q


def recipe_postures(robot: ICub, spec: dict) -> np.ndarray:
    """The postures (N, 29) a recipe's extra training part is drawn around, from its
    ``anchors`` spec ``{"pickup": {"boxes": N, "seed": S, "mirror": bool}}``: those of
    :func:`pickup_postures` towards N boxes of seed S, with their mirror images when
    ``mirror`` is true (what ``sca-gym pickup-postures`` writes)."""
    unknown = set(spec) - {"pickup"}
    if unknown or "pickup" not in spec:
        raise ValueError(f"unknown anchors {sorted(unknown) or spec}; a recipe knows "
                         f"'pickup' (the plain pick-up IK's postures) and 'file' (anchors "
                         f"kept as data)")
    opts = spec["pickup"]
    return pickup_postures(robot, sample_boxes(int(opts["boxes"]), int(opts["seed"])),
                           mirror=bool(opts.get("mirror")))
