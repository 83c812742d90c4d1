"""The QP IK of paper eq. (6): constraint form, QP back ends, pick-up boxes, fallback."""

import numpy as np
import pytest

from sca_gym import Boundary
from sca_gym.benchmarks.ik import CONTACT
from sca_gym.ik import (
    HARD,
    DifferentialIK,
    LearnedCollision,
    NoCollision,
    RepulsionCollision,
    collision_rows,
    pickup,
    position_task,
)
from sca_gym.qp import SOLVERS, make_solver


def test_collision_rows_are_the_papers_linearised_barrier():
    gamma = np.array([5.0, 0.5, 0.0, -0.3, -5.0])
    grad = np.arange(5 * 29, dtype=float).reshape(5, 29)
    C, d = collision_rows(gamma, grad)
    np.testing.assert_array_equal(C, -grad)
    np.testing.assert_allclose(d[:4], np.log(gamma[:4] + 1.0))
    assert d[2] == 0.0  # on the boundary Gamma may not decrease to first order
    assert d[4] == -1.0  # clipped where ln(Gamma + 1) is undefined
    # Free side: the first-order Gamma after a step on the row stays >= 0.
    assert np.all(gamma[:3] - np.log(gamma[:3] + 1.0) >= 0)
    with pytest.raises(ValueError, match="gamma must be"):
        collision_rows(gamma, grad[:3])


def _random_qp(rng, n=35):
    M = rng.normal(size=(40, n))
    return (M.T @ M + 0.05 * np.eye(n), rng.normal(size=n), rng.normal(size=(14, n)),
            0.1 * rng.normal(size=14), rng.normal(size=(10, n)), 0.1 * rng.normal(size=10),
            -0.5 * np.ones(n), 0.5 * np.ones(n))


def test_qp_back_ends_agree_and_report_infeasible_problems():
    rng = np.random.default_rng(0)
    problems = [_random_qp(rng) for _ in range(2)]
    xs = {}
    for name in SOLVERS:
        solver = make_solver(name)
        xs[name] = [solver.solve(*p).x for p in problems]  # second call: update in place
    for name in SOLVERS[1:]:
        for a, b in zip(xs["daqp"], xs[name], strict=True):
            np.testing.assert_allclose(a, b, atol=1e-4)
    H, g, A, b, C, d, lo, hi = problems[0]
    x0 = np.zeros(35)
    x0[0] = 1.0
    infeasible = (H, g, np.vstack([x0, x0]), np.array([0.0, 1.0]), C, d, lo, hi)
    for name in SOLVERS:
        res = make_solver(name).solve(*infeasible)
        assert not res.ok and res.x is None, name
    with pytest.raises(ValueError, match="unknown QP solver"):
        make_solver("cvxgen")


def test_rows_implied_by_the_bounds_are_redundant():
    """DAQP leaves out rows every point of the box satisfies; the optimum is the same
    as OSQP's with every row, and a row that can bind is kept."""
    from sca_gym.qp import implied_by_bounds

    rng = np.random.default_rng(5)
    H, g, A, b, C, d, lo, hi = _random_qp(rng)
    slack = np.maximum(C * lo, C * hi).sum(axis=1)
    d = np.where(np.arange(10) < 6, slack + 0.1, d)  # six redundant rows, four not
    assert implied_by_bounds(C, d, lo, hi).tolist() == [True] * 6 + [False] * 4
    a = make_solver("daqp").solve(H, g, A, b, C, d, lo, hi)
    c = make_solver("osqp").solve(H, g, A, b, C, d, lo, hi)
    np.testing.assert_allclose(a.x, c.x, atol=1e-4)
    assert np.all(C @ a.x <= d + 1e-8)


def test_daqp_lazy_rows_give_the_optimum_with_every_row():
    """DAQP starts from the rows (and bounds) active at its last solve and adds violated
    ones: on a sequence of QPs whose binding rows and bounds change, the same optimum as
    DAQP given every row cold, every row satisfied, and the working set right (one round)
    on most calls."""
    import daqp

    rng = np.random.default_rng(7)
    H, g, A, b, C, d, lo, hi = _random_qp(rng)
    d = np.abs(d) * 0.3  # tight rows: several bind
    solver = make_solver("daqp")
    rounds = []
    for k in range(25):
        gk = g + 0.3 * np.sin(k) * rng.normal(size=35)
        scale = 1.0 + 0.5 * np.cos(k)  # the box moves, as the IK's step box does
        lo_k, hi_k = lo * scale, hi * scale
        res = solver.solve(H, gk, A, b, C, d, lo_k, hi_k)
        rounds.append(solver.rounds)
        n = 35
        full = daqp.solve(H, gk, np.vstack([A, C]), np.concatenate([hi_k, b, d]),
                          np.concatenate([lo_k, b, np.full(10, -1e30)]),
                          np.concatenate([np.zeros(n), np.full(14, 5), np.zeros(10)]
                                         ).astype(np.int32))
        assert res.ok and full[2] == 1
        np.testing.assert_allclose(res.x, full[0], atol=1e-8)
        assert np.all(C @ res.x <= d + 1e-8)
    assert max(rounds) > 1 and rounds.count(1) > len(rounds) // 2


def test_daqp_warm_start_from_active_bounds_keeps_the_optimum():
    """A tight box that moves between solves: bounds active at one optimum start the
    next solve as active (DAQP's warm start); each optimum is the cold solve's."""
    import daqp

    rng = np.random.default_rng(3)
    H, g, A, b, C, d, lo, hi = _random_qp(rng)
    solver = make_solver("daqp")
    warm_bounds = 0
    for k in range(12):
        warm_bounds += int(np.count_nonzero(solver._warm.get(None, (0, 0, []))[2]))
        scale = 0.1 * (1.0 + 0.5 * np.cos(k))
        res = solver.solve(H, g, A, b, C, np.abs(d), lo * scale, hi * scale)
        full = daqp.solve(H, g, np.vstack([A, C]), np.concatenate([hi * scale, b, np.abs(d)]),
                          np.concatenate([lo * scale, b, np.full(10, -1e30)]),
                          np.concatenate([np.zeros(35), np.full(14, 5), np.zeros(10)]
                                         ).astype(np.int32))
        assert res.ok == (full[2] == 1)
        if res.ok:
            np.testing.assert_allclose(res.x, full[0], atol=1e-8)
    assert warm_bounds > 0


def test_daqp_warm_starts_per_context_and_keeps_the_optimum():
    """Two interleaved families of QPs (an IK's first iterations and its later ones):
    the context's memory starts each first-iteration QP with the right working set, and
    every optimum is DAQP's cold solve of all rows."""
    import daqp

    rng = np.random.default_rng(11)
    H, g, A, b, C, d, lo, hi = _random_qp(rng)
    tight = np.abs(d) * 0.3
    solver = make_solver("daqp")
    first_rounds = []
    for k in range(8):
        g_first = g + 0.01 * np.sin(k)  # almost the same first problem every call
        for context, gk, dk in (("first", g_first, tight), (None, -g, np.abs(d) + 5.0)):
            res = solver.solve(H, gk, A, b, C, dk, lo, hi, context=context)
            if context == "first":
                first_rounds.append(solver.rounds)
            full = daqp.solve(H, gk, np.vstack([A, C]), np.concatenate([hi, b, dk]),
                              np.concatenate([lo, b, np.full(10, -1e30)]),
                              np.concatenate([np.zeros(35), np.full(14, 5), np.zeros(10)]
                                             ).astype(np.int32))
            assert res.ok and full[2] == 1
            np.testing.assert_allclose(res.x, full[0], atol=1e-8)
    # the first solve had no memory; later ones start from the last "first" solve
    # instead of the loose problem solved in between
    assert first_rounds[0] > 1 and all(r == 1 for r in first_rounds[1:])


def test_osqp_workspace_is_updated_not_rebuilt():
    rng = np.random.default_rng(1)
    solver = make_solver("osqp")
    solver.solve(*_random_qp(rng))
    workspace = solver._solver
    solver.solve(*_random_qp(rng))
    assert solver._solver is workspace


@pytest.fixture(scope="module")
def standing(robot):
    return pickup.standing_configuration(robot)


def test_learned_sca_avoids_the_collisions_of_no_sca(robot, checker, boundary, standing):
    """On fixed boxes the plain IK self-collides; with the learned rows it does not, the
    feet stay within 1 mm and every joint within its limits (the benchmark's damping)."""
    plain = DifferentialIK(robot, NoCollision(), solver="daqp", damping=pickup.DAMPING)
    learned = DifferentialIK(robot, LearnedCollision(boundary), solver="daqp",
                             damping=pickup.DAMPING)
    for box in pickup.sample_boxes(3, seed=0):
        tasks = pickup.pickup_tasks(robot, standing, box)
        r_plain, r_learned = plain.solve(standing, tasks), learned.solve(standing, tasks)
        assert r_plain.ok and r_learned.ok and r_learned.iterations == 15
        assert checker.in_collision(r_plain.joints, CONTACT)
        assert not checker.in_collision(r_learned.joints, CONTACT)
        for foot in pickup.FEET:
            assert r_learned.errors[f"{foot}_position"] < 1e-3
        assert np.all(r_learned.joints >= robot.lower) and np.all(r_learned.joints <= robot.upper)
        assert pickup.hand_error(r_learned.errors) < 0.25


def _promise_broken(boundary, path, tolerance):
    """Steps of ``path`` (iterations + 1, 36) after which some Gamma_i fell below its
    row's first-order promise L_i = min(Gamma_i - d_i, 0) by more than ``tolerance``."""
    g = boundary.gamma(path[:, 7:]).astype(float)
    d = np.log(np.maximum(g[:-1] + 1.0, np.exp(-1.0)))  # eq. (6)'s right-hand side
    return int((g[1:] < np.minimum(g[:-1] - d, 0.0) - tolerance).any(axis=1).sum())


def test_checked_steps_keep_their_rows_promise_and_the_arm_off_the_leg(robot, checker,
                                                                       boundary, standing):
    """Boxes 336 and 600 of the benchmark: with the rows of eq. (6) alone, steps fall far
    below what their rows promised (a trained Gamma is flat far from the boundary and
    steep near it) and the left arm ends on the leg. With each step checked at the
    posture it reaches (the default), no step breaks its promise by more than the
    tolerance, the arm ends clear of the leg and the hands come within 1 cm as close."""
    boxes = pickup.sample_boxes(601, seed=0)[[336, 600]]
    rows_only = DifferentialIK(robot, LearnedCollision(boundary, trial_rows=0),
                               solver="daqp", damping=pickup.DAMPING)
    strategy = LearnedCollision(boundary)
    checked = DifferentialIK(robot, strategy, solver="daqp", damping=pickup.DAMPING)
    assert strategy.trial_rows == 3 and strategy.tolerance == 0.5
    for box in boxes:
        tasks = pickup.pickup_tasks(robot, standing, box)
        before, after = rows_only.solve(standing, tasks, True), checked.solve(standing, tasks,
                                                                              True)
        assert before.ok and after.ok and after.iterations == 15
        assert _promise_broken(boundary, before.path, 0.5) >= 2
        assert _promise_broken(boundary, after.path, 0.5) == 0
        assert checker.in_collision(before.joints, CONTACT)
        assert not checker.in_collision(after.joints, CONTACT)
        assert pickup.hand_error(after.errors) < pickup.hand_error(before.errors) + 0.01
    assert strategy.corrections > 0


def test_the_path_holds_every_iterate_and_the_pickup_postures_are_its_joints(robot, standing):
    ik = DifferentialIK(robot, NoCollision(), solver="daqp", damping=pickup.DAMPING)
    box = pickup.sample_boxes(1, seed=1)
    tasks = pickup.pickup_tasks(robot, standing, box[0])
    result = ik.solve(standing, tasks, path=True)
    assert result.path.shape == (result.iterations + 1, 36) and result.iterations == 15
    np.testing.assert_array_equal(result.path[0], standing)
    np.testing.assert_array_equal(result.path[-1], result.q)
    assert ik.solve(standing, tasks).path is None
    np.testing.assert_allclose(pickup.pickup_postures(robot, box), result.path[1:, 7:])


_FORKED = {}  # what a forked child inherits


def _rows_in_child(q):
    rows = _FORKED["rows"]
    rows.start(q)  # the parent's worker thread is not in the child: it starts its own
    return rows.threaded, rows(q)


def test_rows_on_a_worker_thread_give_the_same_ik(robot, standing):
    """The learned rows computed on the worker thread while the IK linearises (the
    default on two cores) are the rows computed in line: the same final posture, bit for
    bit, in this process and in a forked child."""
    import multiprocessing

    from sca_gym.boundary import native

    if native.entry() is None:
        pytest.skip("the native kernel was not built (no C compiler at install)")
    boundary = Boundary.load(robot=robot, backend="numba", dtype=np.float32)
    threaded = LearnedCollision(boundary, threaded=True)
    inline = LearnedCollision(boundary, threaded=False)
    tasks = pickup.pickup_tasks(robot, standing, [0.12, -0.12, 0.05])
    q_threaded = DifferentialIK(robot, threaded, solver="daqp").solve(standing, tasks).q
    q_inline = DifferentialIK(robot, inline, solver="daqp").solve(standing, tasks).q
    assert threaded._rows.threaded and not inline._rows.threaded
    np.testing.assert_array_equal(q_threaded, q_inline)
    _FORKED["rows"] = threaded._rows
    with multiprocessing.get_context("fork").Pool(1) as pool:
        on_thread, (C, d) = pool.apply_async(_rows_in_child, (q_inline[7:],)).get(60)
    C_ref, d_ref = inline._rows(q_inline[7:])
    assert on_thread
    np.testing.assert_array_equal(C, C_ref)
    np.testing.assert_array_equal(d, d_ref)


def test_back_ends_give_the_same_ik_solution(robot, boundary, standing):
    tasks = pickup.pickup_tasks(robot, standing, [0.15, -0.1, 0.1])
    finals = [DifferentialIK(robot, LearnedCollision(boundary), solver=s).solve(
        standing, tasks).q for s in SOLVERS]
    for q in finals[1:]:
        np.testing.assert_allclose(q, finals[0], atol=1e-3)


def test_infeasible_qp_falls_back_to_the_given_posture(robot, standing):
    # Both feet pinned (hard) 2 m apart: no step satisfies the equalities.
    feet = [position_task("l_sole", [0.0, 1.0, 0.0], HARD),
            position_task("r_sole", [0.0, -1.0, 0.0], HARD)]
    result = DifferentialIK(robot, solver="daqp").solve(standing, feet)
    assert not result.ok and result.iterations == 0
    assert result.failures[0][0] == 0 and "daqp" in result.failures[0][1]
    np.testing.assert_array_equal(result.q, standing)


def test_repulsion_baseline_pushes_closest_points_apart(robot, standing):
    """Eq. (7): the rows are (J_p1 - J_p2) with target s v_rep, v_rep a unit vector, and
    the point Jacobian matches finite differences of a point fixed on a link."""
    strategy = RepulsionCollision(robot)
    ik = DifferentialIK(robot, strategy, solver="daqp")
    q = standing.copy()
    q[7:] = robot.zero()  # hands sink into the hips: several submodels are close
    ik.errors(q, [])  # updates the kinematics at q
    terms = strategy.terms(ik, q[7:])
    k = len(strategy.last_distances)
    assert k >= 2 and terms.soft_J.shape == (3 * k, 35)
    np.testing.assert_allclose(np.linalg.norm(terms.soft_e.reshape(k, 3), axis=1),
                               strategy.scale)
    point = ik.frame_placement("l_forearm").act(np.array([0.01, 0.02, 0.03]))
    J = strategy._point_jacobian(ik, "l_forearm", point)
    v = np.zeros(35)
    v[6 + robot.index("l_elbow")] = 1e-6
    v[6 + robot.index("torso_pitch")] = -2e-6
    q2 = robot.floating.integrate(q, v)
    ik.errors(q2, [])
    moved = ik.frame_placement("l_forearm").act(np.array([0.01, 0.02, 0.03]))
    np.testing.assert_allclose(moved - point, J @ v, atol=1e-10)


def test_repulsion_of_overlapping_hulls_acts_at_their_centres(robot, standing):
    """Standing, the left upper arm's hull overlaps the chest's: FCL gives no closest
    points (distance -1, both at the world origin), so the row asks the two hull
    centres to separate, with the relative Jacobian of those centres."""
    strategy = RepulsionCollision(robot)
    ik = DifferentialIK(robot, strategy, solver="daqp")
    ik.errors(standing, [])
    terms = strategy.terms(ik, standing[7:])
    assert strategy.last_distances[4] < 0
    k = list(strategy.last_distances).index(4)
    a, b = strategy._pairs[4]
    names = [(strategy.links[i], strategy.links[j]) for i, j in zip(a, b, strict=True)]
    link_a, link_b = next(p for p in names if set(p) == {"l_upper_arm", "chest"})
    centre = {}
    for link in (link_a, link_b):
        pose = ik.frame_placement(link)
        centre[link] = pose.act(strategy._center[strategy.links.index(link)])
    J = (strategy._point_jacobian(ik, link_a, centre[link_a])
         - strategy._point_jacobian(ik, link_b, centre[link_b]))
    v = centre[link_a] - centre[link_b]
    np.testing.assert_allclose(terms.soft_J[3 * k:3 * k + 3], J, atol=1e-12)
    np.testing.assert_allclose(terms.soft_e[3 * k:3 * k + 3],
                               strategy.scale * v / np.linalg.norm(v), atol=1e-12)


def test_bad_configurations_are_refused(robot, standing):
    for damping in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="damping must be (> 0|a finite)"):
            DifferentialIK(robot, damping=damping)
    ik = DifferentialIK(robot)
    with pytest.raises(ValueError, match=r"\(36,\)"):
        ik.solve(standing[7:], [])
    bad = standing.copy()
    bad[7 + robot.index("l_elbow")] = 5.0
    with pytest.raises(ValueError, match="l_elbow"):
        ik.solve(bad, [])


def test_compiled_log3_is_pinocchios_rotation_vector():
    """The IK's compiled task errors use their own log3: equal to pinocchio's on random
    rotations, near the identity and near pi (up to the axis sign at exactly pi)."""
    import pinocchio as pin

    from sca_gym.ik.linearise import kernels

    log3 = kernels()["log3"]
    rng = np.random.default_rng(3)
    for i in range(400):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        theta = (rng.uniform(0, np.pi), rng.uniform(0, 1e-5),
                 np.pi - rng.uniform(0, 2e-3), np.pi)[i % 4]
        R = pin.exp3(axis * theta)
        w, ref = log3(R), pin.log3(R)
        if i % 4 == 3:
            assert min(np.abs(w - ref).max(), np.abs(w + ref).max()) < 1e-9
        else:
            np.testing.assert_allclose(w, ref, atol=1e-9)


def test_compiled_frame_jacobians_are_pinocchios(robot):
    """The IK builds its frames' LOCAL_WORLD_ALIGNED Jacobians from pinocchio's joint
    Jacobians (data.J) over each frame's supporting joints: equal to getFrameJacobian
    for hands, feet, torso and head frames at random floating-base configurations."""
    import pinocchio as pin

    from sca_gym.ik.linearise import kernels

    ik = DifferentialIK(robot, solver="daqp")
    model, data = ik.model, ik.data
    names = ["l_hand", "r_hand", "l_sole", "r_sole", "chest", "root_link", "head",
             "l_elbow_1", "r_lower_leg"]
    fids = [ik.kin.frame_id(n) for n in names]
    support = ik._support(fids)
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        pin.computeJointJacobians(model, data, q)
        placements = np.array([pin.updateFramePlacement(model, data, f).homogeneous
                               for f in fids])
        jcom = rng.normal(size=(3, model.nv))
        stack = np.full((6 * len(fids) + 3, model.nv), np.nan)
        kernels()["frame_jacobians"](ik._joint_J, support, placements, jcom, stack)
        for i, f in enumerate(fids):
            ref = pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(stack[6 * i:6 * i + 6], ref, atol=1e-12)
        assert np.array_equal(stack[-3:], jcom)
