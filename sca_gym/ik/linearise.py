"""The compiled pieces of one IK iteration: task errors and the QP's cost.

``task_errors`` (the errors :mod:`sca_gym.ik.tasks` defines) fills the error vector of
every task in one call from the frames' homogeneous placements: ``p* - p``
(position), ``log(R* R^T)`` (orientation) and ``c* - c`` (com). As a Python loop over
pinocchio objects this was ~4 us per task, a third of an IK iteration's time.

``log3`` is the rotation vector of a rotation matrix, theta in [0, pi]: the usual
``theta / (2 sin theta) vee(R - R^T)``, its series near 0, and near pi (where
``vee(R - R^T)`` vanishes) the axis from the symmetric part,
``R = cos(theta) I + (1 - cos(theta)) a a^T + sin(theta) [a]_x``, its sign from the
skew part.

``normal_equations`` forms the cost of the soft tasks with the slack eliminated,
``H = R + 2 J_s^T W J_s`` and ``g = -2 J_s^T W e_s``, over the soft rows of J;
``qp_terms`` adds the hard rows and the step's box, so that an iteration hands its QP
over after one compiled call (the fancy indexing and clipping it replaces cost ~15 us).
"""

from __future__ import annotations

import numpy as np

POSITION, ORIENTATION, COM = 0, 1, 2  #: task kind codes (the order of tasks.KINDS)

_KERNELS: dict | None = None


def kernels() -> dict:
    """``{"log3": log3(R) -> w (3,), "task_errors": ..., "frame_jacobians": ...,
    "qp_terms": ...}``,
    compiled once (numba, cached on disk)."""
    global _KERNELS
    if _KERNELS is None:
        _KERNELS = _compile()
    return _KERNELS


# compiled helpers called from compiled functions: module globals, not closure cells,
# so that numba's disk cache holds across processes (see sca_gym.qp)
_log3 = _frame_jacobians = _normal_equations = None


def _compile() -> dict:  # pragma: no cover - compiled code
    global _log3, _frame_jacobians, _normal_equations
    import numba

    @numba.njit(cache=True, nogil=True)
    def log3(R):
        c = min(max(0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0), -1.0), 1.0)
        v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        # |v| = 2 sin(theta): atan2 keeps full precision at both ends, where arccos does not
        theta = np.arctan2(0.5 * np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]), c)
        if theta < 1e-4:
            return (0.5 + theta * theta / 12.0) * v  # theta / (2 sin theta), series
        if theta < np.pi - 1e-3:
            return (theta / (2.0 * np.sin(theta))) * v
        # near pi: a_i^2 = (R_ii - c) / (1 - c); the largest component fixes the others
        # through R_ij + R_ji = 2 (1 - c) a_i a_j, the skew part fixes the sign
        a = np.empty(3)
        k = 0
        for i in range(3):
            a[i] = max(R[i, i] - c, 0.0) / (1.0 - c)
            if a[i] > a[k]:
                k = i
        a[k] = np.sqrt(a[k])
        for j in range(3):
            if j != k:
                a[j] = (R[k, j] + R[j, k]) / (2.0 * (1.0 - c) * a[k])
        if a[0] * v[0] + a[1] * v[1] + a[2] * v[2] < 0.0:
            a = -a
        return theta * a / np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])

    @numba.njit(cache=True, nogil=True)
    def frame_jacobians(joint_J, support, placements, jcom, stack):
        """``stack`` (6F + 3, nv): per frame i the LOCAL_WORLD_ALIGNED Jacobian at its
        origin p_i, from the joints' WORLD Jacobians ``joint_J`` (6, nv; pinocchio's
        data.J) over the columns of the joints that ``support`` it (F, nv):
        ``[v; w] = [J_v + J_w x p_i; J_w]``; then the CoM Jacobian ``jcom`` (3, nv)."""
        nv = joint_J.shape[1]
        for f in range(len(placements)):
            px, py, pz = placements[f, 0, 3], placements[f, 1, 3], placements[f, 2, 3]
            r = 6 * f
            for c in range(nv):
                if support[f, c]:
                    wx, wy, wz = joint_J[3, c], joint_J[4, c], joint_J[5, c]
                    stack[r, c] = joint_J[0, c] + wy * pz - wz * py
                    stack[r + 1, c] = joint_J[1, c] + wz * px - wx * pz
                    stack[r + 2, c] = joint_J[2, c] + wx * py - wy * px
                    stack[r + 3, c], stack[r + 4, c], stack[r + 5, c] = wx, wy, wz
                else:
                    for i in range(6):
                        stack[r + i, c] = 0.0
        r = 6 * len(placements)
        for i in range(3):
            for c in range(nv):
                stack[r + i, c] = jcom[i, c]

    @numba.njit(cache=True, nogil=True)
    def task_errors(placements, kinds, slots, target_p, target_R, com, e, joint_J, support,
                    jcom, stack, flat, J):
        """e (3T,): per task k, from the placement (F, 4, 4) of its frame slots[k] and
        its target (target_p[k] (3,) for position and com, target_R[k] (3, 3) for
        orientation); and the task rows J (3T, n): the entries ``flat`` of ``stack``,
        which :func:`frame_jacobians` fills first. One call instead of a pinocchio
        getFrameJacobian (a fresh array) and a copy per frame, and an np.take."""
        _frame_jacobians(joint_J, support, placements, jcom, stack)
        sf, Jf = stack.reshape(-1), J.reshape(-1)
        for i in range(len(flat)):
            Jf[i] = sf[flat[i]]
        for k in range(len(kinds)):
            if kinds[k] == POSITION:
                for i in range(3):
                    e[3 * k + i] = target_p[k, i] - placements[slots[k], i, 3]
            elif kinds[k] == ORIENTATION:
                # R* R^T by hand: numba's @ goes through BLAS, slow for 3 x 3
                M = np.zeros((3, 3))
                R = placements[slots[k]]
                for i in range(3):
                    for j in range(3):
                        for m in range(3):
                            M[i, j] += target_R[k, i, m] * R[j, m]
                w = _log3(M)
                for i in range(3):
                    e[3 * k + i] = w[i]
            else:
                for i in range(3):
                    e[3 * k + i] = target_p[k, i] - com[i]
        return e

    @numba.njit(cache=True, nogil=True, fastmath={"contract"})
    def normal_equations(J, e, rows, w, damping):
        """H (n, n) = diag(2 damping) + 2 sum_r w_r J_r^T J_r and g (n,) =
        -2 sum_r w_r e_r J_r over the soft rows ``rows`` of J (m, n)."""
        n = J.shape[1]
        H = np.zeros((n, n))
        g = np.zeros(n)
        for k in range(len(rows)):
            r = rows[k]
            wr = 2.0 * w[k]
            for i in range(n):
                a = wr * J[r, i]
                if a != 0.0:
                    for j in range(n):
                        H[i, j] += a * J[r, j]
                g[i] -= a * e[r]
        for i in range(n):
            H[i, i] += 2.0 * damping
        return H, g

    @numba.njit(cache=True, nogil=True, fastmath={"contract"})
    def qp_terms(J, e, soft, w, damping, hard, joints, lower_j, upper_j, max_step, lower,
                 upper):
        """One iteration's QP blocks in one call: ``normal_equations`` over the rows
        ``soft``, the equalities ``A = J[hard], b = e[hard]``, and the step's box on the
        joints (the last columns), written into ``lower`` and ``upper``: the distance
        to the joint limits, clipped to +/- ``max_step``."""
        H, g = _normal_equations(J, e, soft, w, damping)
        n = J.shape[1]
        A = np.empty((len(hard), n))
        b = np.empty(len(hard))
        for k in range(len(hard)):
            for j in range(n):
                A[k, j] = J[hard[k], j]
            b[k] = e[hard[k]]
        off = n - len(joints)
        for i in range(len(joints)):
            lower[off + i] = max(lower_j[i] - joints[i], -max_step)
            upper[off + i] = min(upper_j[i] - joints[i], max_step)
        return H, g, A, b

    _log3, _frame_jacobians, _normal_equations = log3, frame_jacobians, normal_equations
    return {"log3": log3, "task_errors": task_errors, "frame_jacobians": frame_jacobians,
            "qp_terms": qp_terms}
