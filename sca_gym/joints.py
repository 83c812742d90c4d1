"""The 29 controlled joints of the iCub and their fixed order.

The order is the one of the authors' reference implementation: torso, left leg,
right leg, left arm, right arm. Feature vectors of submodels keep this order, which
makes the mirror map of every mirrored submodel the identity permutation (see
:mod:`sca_gym.submodels`).
"""

from __future__ import annotations

JOINT_GROUPS: dict[str, tuple[str, ...]] = {
    "torso": ("torso_pitch", "torso_roll", "torso_yaw"),
    "left_leg": (
        "l_hip_pitch", "l_hip_roll", "l_hip_yaw", "l_knee", "l_ankle_pitch", "l_ankle_roll",
    ),
    "right_leg": (
        "r_hip_pitch", "r_hip_roll", "r_hip_yaw", "r_knee", "r_ankle_pitch", "r_ankle_roll",
    ),
    "left_arm": (
        "l_shoulder_pitch", "l_shoulder_roll", "l_shoulder_yaw", "l_elbow",
        "l_wrist_prosup", "l_wrist_pitch", "l_wrist_yaw",
    ),
    "right_arm": (
        "r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow",
        "r_wrist_prosup", "r_wrist_pitch", "r_wrist_yaw",
    ),
}

#: The 29 controlled joints, in the library's fixed order.
JOINT_NAMES: tuple[str, ...] = tuple(j for group in JOINT_GROUPS.values() for j in group)

#: Revolute joints of the URDF that are not controlled; they are held at 0 rad.
HELD_JOINTS: tuple[str, ...] = ("neck_pitch", "neck_roll", "neck_yaw")

#: Joints whose sign flips under the left/right (sagittal) mirror; every other joint
#: keeps its value and swaps side (``l_*`` <-> ``r_*``).
MIRROR_FLIPPED: tuple[str, ...] = ("torso_roll", "torso_yaw")


def mirror_name(joint_or_link: str) -> str:
    """Name of the left/right counterpart (``l_elbow`` <-> ``r_elbow``); central parts map
    to themselves."""
    if joint_or_link.startswith("l_"):
        return "r_" + joint_or_link[2:]
    if joint_or_link.startswith("r_"):
        return "l_" + joint_or_link[2:]
    return joint_or_link
