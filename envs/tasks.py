"""Reaching tasks: where the targets are, the reward, success.

Targets are reachable by construction: each is the hand position at a random posture
of the active joints, drawn uniformly within the limits until PyBullet finds it free of
self-contact (so a solution without self-collision exists).
"""

from __future__ import annotations

import numpy as np

from .robot import ICubUpperBody


class Reach:
    """One hand (``hand``: 0 left, 1 right, or None: drawn per episode) to one target.

    Reward: minus the hand-target distance (m). Success: distance < ``tolerance``."""

    n_targets = 1

    def __init__(self, hand: int | None = None, tolerance: float = 0.05,
                 max_tries: int = 50) -> None:
        self.hand_choice, self.tolerance, self.max_tries = hand, tolerance, max_tries
        self.hands = np.arange(self.n_targets)
        self.targets = np.zeros((self.n_targets, 3))

    def _free_posture(self, robot: ICubUpperBody, rng: np.random.Generator) -> np.ndarray:
        saved = robot.q.copy()
        for _ in range(self.max_tries):
            robot.set_active(robot.lower + rng.random(robot.n_actions) * (robot.upper
                                                                           - robot.lower))
            if not robot.self_contacts():
                break
        positions = robot.hand_positions()
        robot.reset(saved)
        return positions

    def reset(self, robot: ICubUpperBody, rng: np.random.Generator) -> None:
        positions = self._free_posture(robot, rng)
        if self.n_targets == 1:
            hand = int(rng.integers(2)) if self.hand_choice is None else self.hand_choice
            self.hands = np.array([hand])
        else:
            self.hands = np.array([0, 1])
        self.targets = positions[self.hands]

    def distances(self, robot: ICubUpperBody) -> np.ndarray:
        return np.linalg.norm(robot.hand_positions()[self.hands] - self.targets, axis=1)

    def reward(self, distances: np.ndarray) -> float:
        return -float(distances.sum())

    def is_success(self, distances: np.ndarray) -> bool:
        return bool(np.all(distances < self.tolerance))

    def observation(self) -> np.ndarray:
        """Target positions and, for one hand, which hand (one-hot)."""
        onehot = np.eye(2)[self.hands[0]] if self.n_targets == 1 else np.zeros(0)
        return np.concatenate([self.targets.ravel(), onehot])


class BimanualReach(Reach):
    """Both hands to their own targets; reward minus the sum of the two distances."""

    n_targets = 2
