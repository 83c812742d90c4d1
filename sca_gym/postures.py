"""Named reference postures (radians), as data.

Each posture lists only the joints that differ from :meth:`ICub.zero`; use
:func:`posture` to get the full (29,) vector.
"""

from __future__ import annotations

import numpy as np

from .robot import ICub

_ARMS_SYM = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_prosup",
             "wrist_pitch", "wrist_yaw")


def _both_arms(values: tuple[float, ...]) -> dict[str, float]:
    return {f"{side}_{name}": v for side in "lr" for name, v in zip(_ARMS_SYM, values,
                                                                    strict=True)}


POSTURES: dict[str, dict[str, float]] = {
    # zero: the all-zero posture (elbows at their 15 deg lower limit); forearms and
    # hands sink into the hips and the upper arms touch the chest.
    "zero": {},
    # home: standing relaxed, arms slightly abducted and forward, elbows bent. Free.
    "home": _both_arms((-0.3, 0.5, 0.0, 0.8, 0.0, 0.0, 0.0)),
    # hands_crossed: both forearms pushed through each other in front of the belly,
    # found by random search; collided in submodel 1 (arm vs arm) only.
    "hands_crossed": _both_arms((-0.72, 0.531, 1.387, 1.716, 0.957, -1.059, -0.093)),
}


def posture(name: str, robot: ICub) -> np.ndarray:
    """The named posture as a (29,) vector in ``robot.joint_names`` order."""
    if name not in POSTURES:
        raise ValueError(f"unknown posture '{name}'; known: {sorted(POSTURES)}")
    q = robot.zero()
    for joint, value in POSTURES[name].items():
        q[robot.index(joint)] = value
    return q
