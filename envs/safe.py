"""The reaching environments ready-wrapped in the learned :class:`SafetyFilter`."""

from __future__ import annotations

from sca_gym.safety_filter import SafetyFilter

from .core import ICubReachBimanualEnv, ICubReachEnv
from .goal import ICubReachGoalEnv


def _filter_kwargs(kwargs: dict) -> dict:
    return {k: kwargs.pop(k) for k in ("boundary", "solver", "margin", "overlap", "penalty")
            if k in kwargs}


def make_reach_safe(**kwargs) -> SafetyFilter:
    """``ICubReachEnv(**kwargs)`` behind the filter (``boundary``, ``solver``, ``margin``,
    ``overlap``, ``penalty`` go to the filter)."""
    filt = _filter_kwargs(kwargs)
    return SafetyFilter(ICubReachEnv(**kwargs), **filt)


def make_bimanual_safe(**kwargs) -> SafetyFilter:
    """``ICubReachBimanualEnv(**kwargs)`` behind the filter."""
    filt = _filter_kwargs(kwargs)
    return SafetyFilter(ICubReachBimanualEnv(**kwargs), **filt)


def make_reach_goal_safe(**kwargs) -> SafetyFilter:
    """``ICubReachGoalEnv(**kwargs)`` (dict observations, for HER) behind the filter."""
    filt = _filter_kwargs(kwargs)
    return SafetyFilter(ICubReachGoalEnv(**kwargs), **filt)
