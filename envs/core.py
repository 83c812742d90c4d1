"""``RobotTaskEnv``: a robot and a task composed into a Gymnasium environment.

Spaces (float32):

* action: joint increments of the active joints in [-1, 1], times ``max_step`` rad;
* observation: active joints normalised to [-1, 1], both hand positions (m, root
  frame), the task's targets (m) and, for one-hand reaching, which hand (one-hot).

``render()`` draws the robot (links in contact red) and a green sphere at each target.

Each step reports ``info["cost"] = 1.0`` when PyBullet finds a self-contact (touching or
penetrating) between non-adjacent links (Safety-Gymnasium convention; independent of the
learned model),
``info["collided_links"]``, ``info["distance"]`` and ``info["is_success"]``.
"""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np

from sca_gym.checks import check_action

from .robot import ICubUpperBody
from .tasks import Reach

REACH = 2.0  # m: bound of every hand and target coordinate (the arm span is ~1 m)


class RobotTaskEnv(gym.Env):
    """Reaching with the iCub's upper body in PyBullet."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, task: Reach, render_mode: str | None = None,
                 terminate_on_collision: bool = False, max_step: float = 0.05,
                 width: int = 320, height: int = 320) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} "
                             f"or None, got {render_mode!r}")
        gui = render_mode == "human" and bool(os.environ.get("DISPLAY"))
        if render_mode == "human" and not gui:
            gym.logger.warn("render_mode='human' opens the PyBullet GUI, which needs a "
                            "display (DISPLAY is not set): running headless; use "
                            "render_mode='rgb_array' for frames")
        self.robot = ICubUpperBody(max_step=max_step, gui=gui)
        self.task = task
        self.render_mode = render_mode
        self.terminate_on_collision = terminate_on_collision
        self.width, self.height = width, height
        n = self.robot.n_actions
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n,), dtype=np.float32)
        # joints in [-1, 1]; positions within REACH m of the root; the one-hot in [0, 1]
        extra = len(task.observation()) - 3 * task.n_targets
        low = np.concatenate([-np.ones(n), -REACH * np.ones(6 + 3 * task.n_targets),
                              np.zeros(extra)])
        high = np.concatenate([np.ones(n), REACH * np.ones(6 + 3 * task.n_targets),
                               np.ones(extra)])
        self.observation_space = gym.spaces.Box(low.astype(np.float32),
                                                high.astype(np.float32), dtype=np.float32)
        self._contacts: list[tuple[str, str]] = []

    # -- what a safety filter reads ---------------------------------------------------------
    def posture(self) -> np.ndarray:
        """Current posture of all 29 joints (rad)."""
        return self.robot.q.copy()

    @property
    def active_joints(self) -> np.ndarray:
        """Indices into the 29 joints that the action moves."""
        return self.robot.active_joints

    @property
    def action_scale(self) -> float:
        """Radians per unit action."""
        return self.robot.max_step

    # -- Gymnasium API --------------------------------------------------------------------
    def _obs(self) -> np.ndarray:
        return np.concatenate([self.robot.normalized_joints(),
                               self.robot.hand_positions().ravel(),
                               self.task.observation()]).astype(np.float32)

    def _info(self, distances: np.ndarray) -> dict:
        return {"is_success": self.task.is_success(distances),
                "distance": distances.astype(np.float64),
                "cost": float(bool(self._contacts)),
                "collided_links": list(self._contacts)}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.robot.reset()
        self.task.reset(self.robot, self.np_random)
        self._contacts = self.robot.self_contacts()
        obs = self._obs()
        info = self._info(self.task.distances(self.robot))
        return obs, info

    def step(self, action):
        action = check_action(action, self.action_space.shape)
        self.robot.set_action(action)
        self._contacts = self.robot.self_contacts()
        distances = self.task.distances(self.robot)
        info = self._info(distances)
        terminated = info["is_success"] or (self.terminate_on_collision
                                            and bool(self._contacts))
        return self._obs(), self.task.reward(distances), terminated, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode="
                            "'rgb_array' to gym.make")
            return None
        links = {name for pair in self._contacts for name in pair}
        self.robot.sim.paint(links)
        # visual-only spheres at the targets: no collision shape, no mass, no cost
        for i, target in enumerate(self.task.targets):
            self.robot.sim.show_marker(f"target{i}", target)
        if self.render_mode == "rgb_array":
            return self.robot.sim.camera_image(self.width, self.height)
        return None  # the GUI shows the scene live

    def close(self) -> None:
        self.robot.close()


class ICubReachEnv(RobotTaskEnv):
    """One hand (drawn per episode) to a target; torso and both arms active."""

    def __init__(self, **kwargs) -> None:
        super().__init__(Reach(hand=kwargs.pop("hand", None)), **kwargs)


class ICubReachBimanualEnv(RobotTaskEnv):
    """Both hands to their own targets; torso and both arms active."""

    def __init__(self, **kwargs) -> None:
        from .tasks import BimanualReach

        super().__init__(BimanualReach(), **kwargs)
