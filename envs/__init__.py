"""Gymnasium environments of sca-gym (``sca_gym.envs``), registered on ``import sca_gym``.

============================================  =============================================
``sca_gym/ICubReach-v0``                      one hand (drawn per episode) to a target
``sca_gym/ICubReachBimanual-v0``              both hands to their own targets
``sca_gym/ICubReachSafe-v0``                  ICubReach-v0 behind :class:`SafetyFilter`
``sca_gym/ICubReachBimanualSafe-v0``          ICubReachBimanual-v0 behind the filter
``sca_gym/ICubReachGoal-v0``                  ICubReach-v0, goal-conditioned (dict
                                              observations, ``compute_reward``: HER)
``sca_gym/ICubReachBimanualGoal-v0``          ICubReachBimanual-v0, goal-conditioned
``sca_gym/ICubReachGoalSafe-v0``              ICubReachGoal-v0 behind the filter
============================================  =============================================

Fixed-base iCub in PyBullet, torso and both arms active (17 joints), 100 steps per
episode. Example::

    import gymnasium as gym
    import sca_gym  # registers the environments

    env = gym.make("sca_gym/ICubReachSafe-v0", render_mode="rgb_array")
"""

from __future__ import annotations

import gymnasium as gym

MAX_EPISODE_STEPS = 100
ENVS = {
    "sca_gym/ICubReach-v0": "sca_gym.envs.core:ICubReachEnv",
    "sca_gym/ICubReachBimanual-v0": "sca_gym.envs.core:ICubReachBimanualEnv",
    "sca_gym/ICubReachSafe-v0": "sca_gym.envs.safe:make_reach_safe",
    "sca_gym/ICubReachBimanualSafe-v0": "sca_gym.envs.safe:make_bimanual_safe",
    "sca_gym/ICubReachGoal-v0": "sca_gym.envs.goal:ICubReachGoalEnv",
    "sca_gym/ICubReachBimanualGoal-v0": "sca_gym.envs.goal:ICubReachBimanualGoalEnv",
    "sca_gym/ICubReachGoalSafe-v0": "sca_gym.envs.safe:make_reach_goal_safe",
}


def register_envs() -> None:
    for env_id, entry_point in ENVS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point,
                         max_episode_steps=MAX_EPISODE_STEPS)


register_envs()
