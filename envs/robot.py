"""The robot of the reaching environments: a fixed-base iCub whose upper body moves.

Position control by increments: an action a in [-1, 1]^n moves each active joint by
``a * max_step`` radians, clipped to its limits; the posture is set kinematically in
PyBullet (no dynamics), so what the agent commands is exactly what happens and a
self-contact is a property of the posture alone.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sca_gym.checks import check_number
from sca_gym.joints import JOINT_GROUPS
from sca_gym.postures import posture
from sca_gym.robot import ICub
from sca_gym.sim import ICubSim

UPPER_BODY = ("torso", "left_arm", "right_arm")


class ICubUpperBody:
    """Active joints: torso and both arms (17); legs and neck held.

    Args:
        robot: the model; default ``ICub()``.
        groups: joint groups of :data:`sca_gym.joints.JOINT_GROUPS` that move.
        max_step: joint increment per unit action (rad).
        start: named posture the episodes start from (collision-free).
        gui: PyBullet GUI instead of DIRECT.
    """

    hands = ("l_hand", "r_hand")

    def __init__(self, robot: ICub | None = None, groups: Sequence[str] = UPPER_BODY,
                 max_step: float = 0.05, start: str = "home", gui: bool = False) -> None:
        self.model = robot or ICub()
        self.sim = ICubSim(self.model, gui=gui)
        names = [j for g in groups for j in JOINT_GROUPS[g]]
        self.active_joints = np.array(self.model.index(names), dtype=int)
        self.active_names = tuple(names)
        self.max_step = check_number("max_step", max_step, positive=True)
        self.lower = self.model.lower[self.active_joints]
        self.upper = self.model.upper[self.active_joints]
        self.start = posture(start, self.model)
        self.q = self.start.copy()

    @property
    def n_actions(self) -> int:
        return len(self.active_joints)

    def reset(self, q: np.ndarray | None = None) -> None:
        self.q = (self.start if q is None else np.asarray(q, dtype=float)).copy()
        self.sim.set_posture(self.q)

    def set_action(self, action: np.ndarray) -> None:
        """Move the active joints by ``action * max_step`` (clipped to the limits)."""
        target = self.q[self.active_joints] + np.clip(action, -1.0, 1.0) * self.max_step
        self.q[self.active_joints] = np.clip(target, self.lower, self.upper)
        self.sim.set_posture(self.q)

    def set_active(self, values: np.ndarray) -> None:
        """Put the active joints at ``values`` (rad, clipped to the limits)."""
        self.q[self.active_joints] = np.clip(values, self.lower, self.upper)
        self.sim.set_posture(self.q)

    def normalized_joints(self) -> np.ndarray:
        """Active joints scaled to [-1, 1] over their limits."""
        x = (self.q[self.active_joints] - self.lower) / (self.upper - self.lower)
        return 2.0 * x - 1.0

    def hand_positions(self) -> np.ndarray:
        """World positions (2, 3) of the left and right hand (m)."""
        return np.array([self.sim.link_position(h) for h in self.hands])

    def self_contacts(self) -> list[tuple[str, str]]:
        return self.sim.self_contacts()

    def close(self) -> None:
        self.sim.close()
