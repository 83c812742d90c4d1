"""The reaching environments ready-wrapped in the learned :class:`SafetyFilter`.

The registered safe envs' filter is :data:`SAFE_FILTER` unless ``gym.make`` says
otherwise (``boundary``, ``solver``, ``margin``, ``overlap``, ``penalty`` go to the
filter, e.g. ``gym.make("sca_gym/ICubReachSafe-v0", boundary="1cm", margin=0.0,
penalty=0.0)`` for the plain 1 cm filter).
"""

from __future__ import annotations

import copy

from sca_gym.safety_filter import SafetyFilter

from .core import ICubReachBimanualEnv, ICubReachEnv
from .goal import ICubReachGoalEnv

#: The filter the safe envs get, chosen by the safe-RL parity runs (PPO, 200k steps,
#: three seeds; docs/benchmarks/env.md): the 3 cm models (Gamma = 0 at 3 cm from contact
#: for the arm-arm and arm-leg submodels, whose 1 cm networks are a centimetre off where
#: trained agents push), Gamma of the arm-torso submodels 4 and 7 kept above 5 (the 3 cm
#: set has 1 cm networks for them: the upper arm rests 2.7 cm from the chest), and 0.1
#: off the reward per unit of intervention.
SAFE_FILTER: dict = {"boundary": "3cm", "margin": {4: 5.0, 7: 5.0}, "penalty": 0.1}


def _filter_kwargs(kwargs: dict, goal: bool = False) -> dict:
    given = {k: kwargs.pop(k) for k in ("boundary", "solver", "margin", "overlap", "penalty")
             if k in kwargs}
    defaults = copy.deepcopy(SAFE_FILTER)
    if goal:  # HER relabels with compute_reward, the task's alone: no penalty by default
        defaults["penalty"] = 0.0
    return {**defaults, **given}


def make_reach_safe(**kwargs) -> SafetyFilter:
    """``ICubReachEnv(**kwargs)`` behind the filter (:data:`SAFE_FILTER` unless told)."""
    filt = _filter_kwargs(kwargs)
    return SafetyFilter(ICubReachEnv(**kwargs), **filt)


def make_bimanual_safe(**kwargs) -> SafetyFilter:
    """``ICubReachBimanualEnv(**kwargs)`` behind the filter."""
    filt = _filter_kwargs(kwargs)
    return SafetyFilter(ICubReachBimanualEnv(**kwargs), **filt)


def make_reach_goal_safe(**kwargs) -> SafetyFilter:
    """``ICubReachGoalEnv(**kwargs)`` (dict observations, for HER) behind the filter, with
    no penalty unless told (the step's reward must be ``compute_reward``'s)."""
    filt = _filter_kwargs(kwargs, goal=True)
    return SafetyFilter(ICubReachGoalEnv(**kwargs), **filt)
