"""Small dense quadratic programs behind one interface.

Every solver here solves

.. math::

    \\min_x \\tfrac12 x^T H x + g^T x \\quad \\text{s.t.} \\quad
    A_{eq} x = b_{eq}, \\quad C x \\le d, \\quad l \\le x \\le u,

with dense numpy arrays. The IK (:mod:`sca_gym.ik`) and the safety filter
(:class:`sca_gym.SafetyFilter`) call one solver per iteration or step with new matrix
values but the same shapes, so each back end keeps its workspace between calls:

* ``"osqp"``: OSQP (ADMM, sparse). The matrices are stored with a full (dense) sparsity
  pattern so that new values go in with ``update(Px=..., Ax=...)`` instead of a new
  setup; OSQP still re-factorises on every value change. Warm-started from the last x.
* ``"daqp"``: DAQP, a dual active-set solver for small dense problems (the fastest here);
  inequality rows go to it lazily and exactly (rows implied by the bounds never, the
  others when the solution without them violates them; see :class:`DAQPSolver`).
* ``"proxsuite"``: ProxQP's dense back end, warm-started.

A failed or infeasible solve returns ``QPResult(x=None, ok=False, status=...)``; callers
decide the fallback (the IK and the filter keep the posture: ``dq = 0``). A constraint
row ``C_i, d_i`` that is not finite is a ValueError before any solver sees it: solvers
treat a NaN row as satisfied, so it would be a constraint silently dropped (a NaN
Gamma from a broken model would let every step through).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SOLVERS = ("daqp", "osqp", "proxsuite")
DAQP_OVERDETERMINED_INITIAL = -6  #: DAQP's exit flag for a warm start it cannot use


@dataclass
class QPResult:
    """Outcome of one solve: ``x`` (n,) or None when ``ok`` is False."""

    x: np.ndarray | None
    ok: bool
    status: str


def implied_by_bounds(C: np.ndarray, d: np.ndarray, lower: np.ndarray,
                      upper: np.ndarray) -> np.ndarray:
    """Which rows of ``C x <= d`` (m,) every x in the box [lower, upper] satisfies:
    ``max_box C_i x = sum_j max(C_ij l_j, C_ij u_j) <= d_i``. Such rows are redundant,
    so dropping them leaves the feasible set, and the optimum, unchanged."""
    return _kernels()["implied"](np.asarray(C, dtype=float), np.asarray(d, dtype=float),
                                 np.asarray(lower, dtype=float),
                                 np.asarray(upper, dtype=float))


_KERNELS: dict | None = None
# Compiled helpers that compiled functions call are module globals, not closure cells:
# numba keys its disk cache on a closure's contents, and a dispatcher pickles with a
# per-process id, so a closure over one was compiled anew in every process (6.5 s at
# the first DAQP solve of a safety filter or an IK).
_nonfinite_row = _implied = _first_set = _daqp_arrays = None


def _kernels() -> dict:
    """Compiled helpers: ``implied`` (:func:`implied_by_bounds`), ``daqp_arrays``,
    DAQP's stacked constraints from the blocks in one call (as numpy calls these were
    ~30 us of an IK iteration), and ``first_set`` and ``check``, the lazy rows'
    bookkeeping of :class:`DAQPSolver` (``first_round``: the first set and its arrays in
    one call, each call of a compiled function costing ~1-2 us)."""
    global _KERNELS, _nonfinite_row, _implied, _first_set, _daqp_arrays
    if _KERNELS is None:
        import numba

        @numba.njit(cache=True, nogil=True)
        def nonfinite_row(C, d):  # pragma: no cover - compiled
            """The first row i of ``C x <= d`` with a NaN or inf, or -1."""
            for i in range(len(d)):
                if not np.isfinite(d[i]):
                    return i
                for j in range(C.shape[1]):
                    if not np.isfinite(C[i, j]):
                        return i
            return -1

        @numba.njit(cache=True, nogil=True)
        def implied(C, d, lower, upper):  # pragma: no cover - compiled
            out = np.empty(len(d), dtype=np.bool_)
            for i in range(len(d)):
                s = 0.0
                for j in range(C.shape[1]):
                    s += max(C[i, j] * lower[j], C[i, j] * upper[j])
                out[i] = s <= d[i]
            return out

        @numba.njit(cache=True, nogil=True)
        def daqp_arrays(A_eq, b_eq, C, d, lower, upper, use, bounds, working):  # pragma: no cover
            """A = [A_eq; C_use], bu = [upper, b_eq, d_use], bl = [lower, b_eq, -1e30],
            sense over the rows ``use`` (m,) of C: 5 on the equalities; DAQP's warm
            start, ``bounds`` (n,) on the simple bounds and 1 (active) on the rows of
            ``working`` (when it has one entry per row of C)."""
            n, m_eq = len(lower), len(b_eq)
            keep = np.flatnonzero(use)
            m = m_eq + len(keep)
            A = np.empty((m, n))
            A[:m_eq] = A_eq
            bu, bl = np.empty(n + m), np.empty(n + m)
            bu[:n], bl[:n] = upper, lower
            bu[n:n + m_eq], bl[n:n + m_eq] = b_eq, b_eq
            for r in range(len(keep)):
                A[m_eq + r] = C[keep[r]]
                bu[n + m_eq + r], bl[n + m_eq + r] = d[keep[r]], -1e30
            sense = np.zeros(n + m, dtype=np.int32)
            if len(bounds) == n:
                sense[:n] = bounds
            sense[n:n + m_eq] = 5
            if len(working) == len(d):
                for r in range(len(keep)):
                    if working[keep[r]]:
                        sense[n + m_eq + r] = 1
            return A, bu, bl, sense

        @numba.njit(cache=True, nogil=True)
        def bound_sense(lam, n):  # pragma: no cover - compiled
            """DAQP's warm-start flags of the simple bounds from their multipliers:
            1 active at the upper bound (lam > 0), 3 at the lower (lam < 0), else 0."""
            out = np.zeros(n, dtype=np.int32)
            for j in range(n):
                if lam[j] > 0.0:
                    out[j] = 1
                elif lam[j] < 0.0:
                    out[j] = 3
            return out

        @numba.njit(cache=True, nogil=True)
        def first_set(C, d, lower, upper, working, last_x):  # pragma: no cover
            """The rows that can bind (not implied by the box), and of them those in
            ``working`` (the last solve's active rows) when it has one entry per row,
            and those the last solution ``last_x`` violates (the IK's next iteration
            tends to push the same way: 20 % of its iterations needed a second round
            without these, 9 % with them)."""
            candidate = ~_implied(C, d, lower, upper)
            use = np.zeros(len(d), dtype=np.bool_)
            if len(working) == len(d):
                use = candidate & working
            if len(last_x) == C.shape[1]:
                for i in range(len(d)):
                    if candidate[i] and not use[i]:
                        s = 0.0
                        for j in range(len(last_x)):
                            s += C[i, j] * last_x[j]
                        use[i] = s > d[i]
            return candidate, use

        @numba.njit(cache=True, nogil=True)
        def check(C, d, x, candidate, use, tol):  # pragma: no cover - compiled
            """Adds to ``use`` the candidate rows that x violates by more than tol;
            returns (any added, x finite, the rows of ``use`` active at x)."""
            finite = True
            for j in range(len(x)):
                finite = finite and np.isfinite(x[j])
            added = False
            active = np.zeros(len(d), dtype=np.bool_)
            for i in range(len(d)):
                s = d[i]
                for j in range(len(x)):
                    s -= C[i, j] * x[j]
                if candidate[i] and not use[i] and s < -tol:
                    use[i] = True
                    added = True
                active[i] = use[i] and s <= 1e-7
            return added, finite, active

        @numba.njit(cache=True, nogil=True)
        def first_round(A_eq, b_eq, C, d, lower, upper, working, last_x,
                        bounds):  # pragma: no cover - compiled
            """The first non-finite row of C, d (-1: none), then ``first_set`` and the
            first round's ``daqp_arrays``, in one call."""
            bad = _nonfinite_row(C, d)
            candidate, use = _first_set(C, d, lower, upper, working, last_x)
            A, bu, bl, sense = _daqp_arrays(A_eq, b_eq, C, d, lower, upper, use, bounds,
                                            working)
            return bad, candidate, use, A, bu, bl, sense

        _nonfinite_row, _implied, _first_set, _daqp_arrays = (nonfinite_row, implied,
                                                              first_set, daqp_arrays)
        _KERNELS = {"implied": implied, "daqp_arrays": daqp_arrays,
                    "first_round": first_round, "check": check, "bound_sense": bound_sense}
    return _KERNELS


class QPSolver:
    """Base class: ``solve(H, g, A_eq, b_eq, C, d, lower, upper, context=None)``; empty
    blocks may be arrays with zero rows. Solvers that warm-start do so from the last
    solve, or, given a ``context`` key, from the last solve given the same key (the
    IK's first iteration looks like the previous IK call's first iteration, not like
    its last one)."""

    name = "base"

    def solve(self, H: np.ndarray, g: np.ndarray, A_eq: np.ndarray, b_eq: np.ndarray,
              C: np.ndarray, d: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              context: str | None = None) -> QPResult:
        """Solve; ValueError when a row of ``C x <= d`` is not finite."""
        C = np.asarray(C, dtype=float).reshape(-1, len(g))
        d = np.asarray(d, dtype=float)
        finite = np.isfinite(C).all(axis=1) & np.isfinite(d)
        if not finite.all():
            nonfinite_rows(C, d, int(np.argmin(finite)))
        return self._solve(H, g, A_eq, b_eq, C, d, lower, upper, context)

    def _solve(self, H, g, A_eq, b_eq, C, d, lower, upper, context):  # pragma: no cover
        raise NotImplementedError


def nonfinite_rows(C: np.ndarray, d: np.ndarray, row: int) -> None:
    """The error for a constraint row that is not finite (never an unconstrained step)."""
    raise ValueError(f"QP constraint row {row} is not finite (C {C[row].tolist()[:4]}..., "
                     f"d {d[row]}): Gamma or its gradient is NaN or inf; check the model's "
                     "weights and the margin")


_COLD = (np.zeros(0, dtype=bool), np.zeros(0), np.zeros(0, dtype=np.int32))  # no memory


class DAQPSolver(QPSolver):
    """DAQP: simple bounds first, then equalities (sense 5), then inequalities.

    Inequality rows go to DAQP lazily (constraint generation), which is exact: rows
    implied by the box are left out (:func:`implied_by_bounds`); of the others DAQP
    first gets only the working set, the rows that were active at the previous solve of
    the same shape (an IK's next iteration, a filter's next step) or that the previous
    solution violates; the solution is checked against every row, and violated rows join
    the set and the QP is solved again. Each round solves a relaxation of the full
    problem, so once its (unique, H > 0) optimum satisfies every row it is the full
    problem's optimum, and a relaxation that is infeasible proves the full problem
    infeasible. Most IK iterations and filter steps then solve with zero to two collision
    rows instead of ten.

    DAQP also starts from the bounds and rows active at the previous optimum (its
    ``sense`` flags), a warm start that changes its path, not its optimum: in the IK it
    halves DAQP's iterations (6.4 -> 3.5 without collision rows, 8.5 -> 3.8 with).

    "Previous" is the last solve, or the last solve with the same ``context`` key: an
    IK's first iteration looks like the previous IK call's first iteration, not like
    its last (in the pick-up benchmark, 39 of 40 first iterations needed a second
    round when they followed the last one)."""

    name = "daqp"

    def __init__(self, iter_limit: int = 1000, tol: float = 1e-9) -> None:
        import daqp

        self._daqp = daqp
        self.iter_limit = iter_limit
        self.tol = tol  #: violation of a row left out that sends it to DAQP
        k = _kernels()
        self._arrays, self._first_round, self._check, self._bound_sense = (
            k["daqp_arrays"], k["first_round"], k["check"], k["bound_sense"])
        # per context key (None: the last solve): the rows active at its optimum, its x,
        # the simple bounds active
        self._warm: dict[str | None, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.rounds = 0  #: DAQP solves in the last call (1 when the working set was right)

    def solve(self, H, g, A_eq, b_eq, C, d, lower, upper, context=None):
        # the row check rides in the first round's compiled call (one call, not two)
        n = len(g)
        A_eq = np.asarray(A_eq, dtype=float).reshape(-1, n)
        b_eq = np.asarray(b_eq, dtype=float)
        C = np.asarray(C, dtype=float).reshape(-1, n)
        d = np.asarray(d, dtype=float)
        working, last_x, bounds = self._warm.get(context, self._warm.get(None, _COLD))
        bad, candidate, use, A, bu, bl, sense = self._first_round(
            A_eq, b_eq, C, d, lower, upper, working, last_x, bounds)
        if bad >= 0:
            nonfinite_rows(C, d, bad)
        self.rounds = 0
        while True:
            self.rounds += 1
            x, _, flag, info = self._daqp.solve(H, g, A, bu, bl, sense,
                                                iter_limit=self.iter_limit)
            if flag == DAQP_OVERDETERMINED_INITIAL:  # a warm start DAQP cannot use: cold
                sense[:n] = 0
                sense[n + len(b_eq):] = 0
                x, _, flag, info = self._daqp.solve(H, g, A, bu, bl, sense,
                                                    iter_limit=self.iter_limit)
            added, finite, active = self._check(C, d, x, candidate, use, self.tol)
            if flag != 1 or not finite:
                self._warm.pop(context, None)
                self._warm.pop(None, None)
                return QPResult(None, False, _daqp_failure(flag) if flag != 1 else
                                "daqp returned a non-finite solution")
            if not added:
                break
            A, bu, bl, sense = self._arrays(A_eq, b_eq, C, d, lower, upper, use,
                                            self._bound_sense(info["lam"], n), active)
        # the rows and bounds active at this optimum: the next warm start
        self._warm[None] = self._warm[context] = (active, x, self._bound_sense(info["lam"], n))
        return QPResult(np.asarray(x), True, "solved")


#: DAQP's exit flags (daqp/include/constants.h) other than 1 (solved) and 2 (soft)
_DAQP_FLAGS = {-1: "infeasible", -2: "cycling detected", -3: "unbounded",
               -4: "iteration limit reached", -5: "non-convex problem",
               -6: "overdetermined initial active set"}


def _daqp_failure(flag: int) -> str:
    return f"daqp {_DAQP_FLAGS.get(int(flag), 'failed')} (exitflag {flag})"


class OSQPSolver(QPSolver):
    """OSQP with a dense sparsity pattern, updated in place and warm-started."""

    name = "osqp"

    def __init__(self, eps: float = 1e-6, max_iter: int = 4000) -> None:
        import osqp
        from scipy import sparse

        self._osqp, self._sparse = osqp, sparse
        self.eps, self.max_iter = eps, max_iter
        self._shape: tuple[int, int, int] | None = None
        self._solver = None

    def _stack(self, A_eq, C, n):
        return np.vstack([A_eq, C, np.eye(n)])

    def _solve(self, H, g, A_eq, b_eq, C, d, lower, upper, context=None):
        n = H.shape[0]
        A = self._stack(A_eq, C, n)
        lo = np.concatenate([b_eq, np.full(C.shape[0], -np.inf), lower])
        hi = np.concatenate([b_eq, d, upper])
        # A tiny offset keeps every entry in the pattern even when a value is exactly 0.
        H_up = np.triu(H)
        shape = (n, A_eq.shape[0], C.shape[0])
        if self._solver is None or shape != self._shape:
            self._P_pattern = self._sparse.csc_matrix(np.triu(np.ones((n, n))))
            self._A_pattern = self._sparse.csc_matrix(np.ones(A.shape))
            P = self._P_pattern.copy()
            P.data = H_up.T[np.triu(np.ones((n, n), bool)).T]
            Am = self._A_pattern.copy()
            Am.data = A.T.ravel()
            self._solver = self._osqp.OSQP()
            self._solver.setup(P, g, Am, lo, hi, verbose=False, eps_abs=self.eps,
                               eps_rel=self.eps, max_iter=self.max_iter, polishing=False,
                               warm_starting=True)
            self._shape = shape
            self._triu = np.triu(np.ones((n, n), bool)).T
        else:
            # CSC data is column-major: the transpose's row-major ravel.
            self._solver.update(Px=H_up.T[self._triu], Ax=A.T.ravel(), q=g, l=lo, u=hi)
        res = self._solver.solve(raise_error=False)
        status = str(res.info.status)
        if res.info.status_val not in (1, 2) or res.x is None or not np.all(
                np.isfinite(res.x)):
            return QPResult(None, False, f"osqp {status}")
        return QPResult(np.asarray(res.x).copy(), True, status)


class ProxsuiteSolver(QPSolver):
    """ProxQP dense back end, rebuilt when the problem size changes, warm-started."""

    name = "proxsuite"

    def __init__(self, eps: float = 1e-9) -> None:
        # 1e-9: at 1e-7 a warm-started solve drifted from DAQP and OSQP (0.04 rad after
        # ten pick-up IK iterations with the points networks' rows); at 1e-9 they agree
        # to 3e-9 rad
        import proxsuite

        self._proxsuite = proxsuite
        self.eps = eps
        self._qp = None
        self._shape: tuple[int, int, int] | None = None

    def _init(self, H, g, A_eq, b_eq, C_all, lo, hi, shape) -> None:
        dense = self._proxsuite.proxqp.dense
        self._qp = dense.QP(shape[0], shape[1], shape[2] + shape[0])
        self._qp.settings.eps_abs = self.eps
        self._qp.settings.initial_guess = (
            self._proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT)
        self._qp.init(H, g, A_eq if shape[1] else None, b_eq if shape[1] else None, C_all,
                      lo, hi)
        self._shape = shape

    def _solve(self, H, g, A_eq, b_eq, C, d, lower, upper, context=None):
        n, m_eq, m_in = H.shape[0], A_eq.shape[0], C.shape[0]
        C_all = np.vstack([C, np.eye(n)])
        lo = np.concatenate([np.full(m_in, -1e20), lower])
        hi = np.concatenate([d, upper])
        solved = self._proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        if self._qp is None or self._shape != (n, m_eq, m_in):
            self._init(H, g, A_eq, b_eq, C_all, lo, hi, (n, m_eq, m_in))
        else:
            self._qp.update(H, g, A_eq if m_eq else None, b_eq if m_eq else None, C_all,
                            lo, hi)
        self._qp.solve()
        if self._qp.results.info.status != solved:
            # A warm start from a distant problem can end in a false infeasibility
            # verdict: retry once from scratch before reporting a failure.
            self._init(H, g, A_eq, b_eq, C_all, lo, hi, (n, m_eq, m_in))
            self._qp.solve()
        status = self._qp.results.info.status
        if status != solved:
            return QPResult(None, False, f"proxsuite {status}")
        return QPResult(np.asarray(self._qp.results.x).copy(), True, "solved")


def make_solver(name: str = "osqp") -> QPSolver:
    """A fresh solver by name: one of :data:`SOLVERS`."""
    classes = {"daqp": DAQPSolver, "osqp": OSQPSolver, "proxsuite": ProxsuiteSolver}
    if name not in classes:
        raise ValueError(f"unknown QP solver '{name}'; choose one of {SOLVERS}")
    return classes[name]()
