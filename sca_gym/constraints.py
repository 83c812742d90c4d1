"""The learned self-collision constraint of the paper's eq. (6).

For each submodel i, with Gamma_i(q) > 0 free and < 0 collided, the joint step dq must
satisfy the linearised barrier

.. math::

    -\\nabla\\Gamma_i(q)^T \\Delta q \\le \\ln(\\Gamma_i(q) + 1),

so that to first order Gamma_i(q + dq) >= Gamma_i(q) - ln(Gamma_i(q) + 1). Far from the
boundary the right-hand side is positive and the row is slack; as Gamma_i approaches 0
it tightens to 0, and inside the collided region it is negative: the step must climb
the gradient. ln is undefined for Gamma_i <= -1, so the right-hand side is clipped below
at ``floor`` (default -1, reached at Gamma_i = e^-1 - 1 = -0.63): a posture deep in
collision must raise each violated Gamma_i by at least 1 per step, as the authors' code
does for Gamma <= 0. The IK (:mod:`sca_gym.ik`) and the safety filter
(:class:`sca_gym.SafetyFilter`) share this function.
"""

from __future__ import annotations

import numpy as np


def collision_rows(gamma: np.ndarray, grad: np.ndarray, floor: float = -1.0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``C dq <= d`` of the learned self-collision constraint.

    Args:
        gamma: Gamma per submodel, (10,).
        grad: its gradient with respect to the joints in radians, (10, 29).
        floor: lower clip of the right-hand side.

    Returns:
        ``C = -grad`` (10, 29) and ``d = max(ln(gamma + 1), floor)`` (10,).
    """
    if gamma.ndim != 1 or grad.ndim != 2 or grad.shape[0] != gamma.shape[0]:
        raise ValueError(f"gamma must be (k,) and grad (k, n); got {gamma.shape} and "
                         f"{grad.shape}")
    return -grad, np.log(np.maximum(gamma + 1.0, np.exp(floor)))
