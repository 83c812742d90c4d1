"""Gradient-guided sampling: collided samples pushed out along grad Gamma.

A uniform sample x of the planned joints is kept when it is free. When it is collided
for the learned boundary, Newton steps on the most violated submodel k,

.. math::

    x \\leftarrow x + \\frac{\\gamma^* - \\Gamma_k(x)}{\\|\\nabla\\Gamma_k(x)\\|^2}
    \\nabla\\Gamma_k(x), \\qquad \\gamma^* = \\text{margin} + \\text{overshoot},

(clipped to the joint limits) move it out; a step that overshoots far into the free
space is then bisected back (``bisections`` halvings between the last collided and the
first free point), so that samples land just beyond the boundary, next to obstacles,
where narrow passages are. At most ``steps`` steps; a sample that is still collided is
reported as such.

OMPL routes (2.0.1 Python bindings): PRM and PRM* take a ``ob.ValidStateSampler``
(:class:`GradientValidStateSampler` through ``si.setValidStateSamplerAllocator``); the
RRT family never calls one, so :class:`~sca_gym.planners.rrt_connect.GuidedRRTConnect`
draws its samples from :class:`GradientGuidedSampler` itself.
"""

from __future__ import annotations

import numpy as np
from ompl import base as ob


class GradientGuidedSampler:
    """Samples of the planned joints, collided ones pushed out (see the module docs).

    Args:
        validity: a :class:`~sca_gym.planners.validity.LearnedValidity`.
        steps: Newton steps at most per sample.
        overshoot: how far beyond the margin (Gamma units) a pushed sample lands.
        guided: False gives plain uniform sampling (the comparison baseline).
    """

    def __init__(self, validity, steps: int = 5, overshoot: float = 0.5,
                 guided: bool = True, seed: int | None = None, bisections: int = 8) -> None:
        self.validity = validity
        self.steps, self.overshoot, self.guided = steps, overshoot, guided
        self.bisections = bisections
        self.rng = np.random.default_rng(seed)
        self.calls = 0
        self.pushed = 0
        self.push_failures = 0

    def uniform(self) -> np.ndarray:
        p = self.validity.problem
        return p.lower + self.rng.random(p.dim) * (p.upper - p.lower)

    def push(self, x: np.ndarray) -> tuple[np.ndarray, bool]:
        """``(x', free)``: x moved out of collision by Newton steps on Gamma."""
        p, target = self.validity.problem, self.validity.margin + self.overshoot
        previous = x
        for _ in range(self.steps + 1):
            gamma, grad = self.validity.gamma_and_grad(x)
            k = int(np.argmin(gamma))
            if gamma[k] > self.validity.margin:
                return (x if x is previous else self._bisect(previous, x)), True
            g = grad[k]
            norm2 = float(g @ g)
            if norm2 < 1e-12:
                break
            previous = x
            x = np.clip(x + (target - gamma[k]) / norm2 * g, p.lower, p.upper)
        return x, False

    def _bisect(self, collided: np.ndarray, free: np.ndarray) -> np.ndarray:
        for _ in range(self.bisections):
            mid = 0.5 * (collided + free)
            if self.validity.gamma_q(self.validity.problem.full(mid)).min() > (
                    self.validity.margin):
                free = mid
            else:
                collided = mid
        return free

    def sample(self) -> np.ndarray:
        """One sample: uniform, pushed out of collision when ``guided``."""
        self.calls += 1
        x = self.uniform()
        if not self.guided:
            return x
        gamma = self.validity.gamma_q(self.validity.problem.full(x))
        if gamma.min() > self.validity.margin:
            return x
        self.pushed += 1
        x, free = self.push(x)
        self.push_failures += not free
        return x


class GradientValidStateSampler(ob.ValidStateSampler):
    """``ob.ValidStateSampler`` for the PRM family: a free sample, pushed when needed."""

    def __init__(self, si: ob.SpaceInformation, sampler: GradientGuidedSampler,
                 attempts: int = 10) -> None:
        super().__init__(si)
        self.sampler = sampler
        self.attempts = attempts

    def sample(self, state) -> bool:
        problem = self.sampler.validity.problem
        for _ in range(self.attempts):
            x = self.sampler.sample()
            if self.sampler.validity.valid(x):
                problem.to_state(x, state)
                return True
        return False

    def sampleNear(self, state, near, distance: float) -> bool:
        return self.sample(state)
