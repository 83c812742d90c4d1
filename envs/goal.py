"""Goal-conditioned reaching: the gymnasium-robotics convention, for HER.

Observations are dicts:

* ``observation``: the active joints normalised to [-1, 1], both hand positions (m)
  and, for one-hand reaching, which hand (one-hot);
* ``achieved_goal``: the reaching hand positions (3 per target, m);
* ``desired_goal``: the targets (3 per target, m).

:meth:`GoalReachEnv.compute_reward` is vectorised over leading axes, so that
stable-baselines3's ``HerReplayBuffer`` can relabel whole batches: the reward is minus
the summed hand-target distances, the same as the plain envs' step reward.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from .core import REACH, RobotTaskEnv
from .tasks import BimanualReach, Reach


class GoalReachEnv(RobotTaskEnv):
    """A :class:`RobotTaskEnv` with dict observations and ``compute_reward``."""

    def __init__(self, task: Reach, **kwargs) -> None:
        super().__init__(task, **kwargs)
        flat = self.observation_space
        n_goal = 3 * task.n_targets
        # the flat observation minus its targets block: joints, hands, one-hot
        keep = np.r_[0:self.robot.n_actions + 6, self.robot.n_actions + 6 + n_goal:flat.shape[0]]
        self._keep = keep
        goal = gym.spaces.Box(-REACH, REACH, (n_goal,), dtype=np.float32)
        self.observation_space = gym.spaces.Dict({
            "observation": gym.spaces.Box(flat.low[keep], flat.high[keep], dtype=np.float32),
            "achieved_goal": goal, "desired_goal": goal})

    def _obs(self) -> dict:
        flat = super()._obs()
        hands = self.robot.hand_positions()[self.task.hands].ravel()
        return {"observation": flat[self._keep],
                "achieved_goal": hands.astype(np.float32),
                "desired_goal": self.task.targets.ravel().astype(np.float32)}

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray | float:
        """Minus the summed distances of the goals' 3-vectors; any leading batch axes."""
        a = np.asarray(achieved_goal, dtype=np.float64)
        d = np.asarray(desired_goal, dtype=np.float64)
        gap = (a - d).reshape(*a.shape[:-1], -1, 3)
        reward = -np.linalg.norm(gap, axis=-1).sum(axis=-1)
        return float(reward) if np.ndim(reward) == 0 else reward

    def compute_terminated(self, achieved_goal, desired_goal, info) -> np.ndarray | bool:
        gap = (np.asarray(achieved_goal) - np.asarray(desired_goal)).reshape(
            *np.shape(achieved_goal)[:-1], -1, 3)
        done = (np.linalg.norm(gap, axis=-1) < self.task.tolerance).all(axis=-1)
        return bool(done) if np.ndim(done) == 0 else done

    def compute_truncated(self, achieved_goal, desired_goal, info) -> np.ndarray | bool:
        return np.zeros(np.shape(achieved_goal)[:-1], dtype=bool) if np.ndim(
            achieved_goal) > 1 else False


class ICubReachGoalEnv(GoalReachEnv):
    """One hand (drawn per episode) to a target, goal-conditioned."""

    def __init__(self, **kwargs) -> None:
        super().__init__(Reach(hand=kwargs.pop("hand", None)), **kwargs)


class ICubReachBimanualGoalEnv(GoalReachEnv):
    """Both hands to their own targets, goal-conditioned."""

    def __init__(self, **kwargs) -> None:
        super().__init__(BimanualReach(), **kwargs)
