"""OMPL plugin: problems, checkers, certified motions, guided sampling, verification."""

import math
import os

import numpy as np
import pytest
from sca_gym.planners import (
    PRESETS,
    BoxLipschitz,
    GradientGuidedSampler,
    GuidedRRTConnect,
    JointSpaceProblem,
    LearnedValidity,
    MeshValidity,
    global_lipschitz,
    plan,
    verify_path,
)
from sca_gym.planners.queries import load_queries

from sca_gym.boundary import native
from sca_gym.boundary.boundary import models_folder
from sca_gym.postures import posture
from sca_gym.silence import silenced


@pytest.fixture(scope="module")
def arms(robot):
    return JointSpaceProblem(robot, "arms")


@pytest.fixture(scope="module")
def learned(arms, boundary):
    return LearnedValidity(arms, boundary)


def test_presets_cover_the_joint_sets(robot):
    dims = {name: JointSpaceProblem(robot, name).dim for name in PRESETS}
    assert dims == {"arms": 14, "upper_body": 17, "whole_body": 29}
    p = JointSpaceProblem(robot, "arms")
    assert p.submodels() == (1, 2, 3, 4, 5, 6, 7)
    np.testing.assert_array_equal(p.full(p.reduce(p.hold)), p.hold)
    with pytest.raises(ValueError, match="unknown joint preset"):
        JointSpaceProblem(robot, "tail")


def _easy_query(robot):
    start = posture("home", robot)
    goal = start.copy()
    goal[robot.index("l_elbow")] += 0.4
    goal[robot.index("r_shoulder_pitch")] -= 0.3
    return start, goal


def test_an_easy_query_solves_with_both_checkers(robot, arms, learned, checker):
    start, goal = _easy_query(robot)
    for validity in (learned, MeshValidity(arms, checker)):
        result = plan(arms, start, goal, validity, planner="RRTConnect", time_limit=20.0)
        assert result.solved, validity.name
        np.testing.assert_allclose(result.path[0], start, atol=1e-9)
        np.testing.assert_allclose(result.path[-1], goal, atol=1e-9)
        assert verify_path(result.path, checker, 0.05, arms.submodels()).valid


def test_a_goal_in_collision_is_refused_before_planning(robot, arms, learned):
    with pytest.raises(ValueError, match="goal posture is in collision for the learned"):
        plan(arms, posture("home", robot), posture("hands_crossed", robot), learned)
    with pytest.raises(ValueError, match="outside its limits"):
        bad = posture("home", robot)
        bad[robot.index("l_elbow")] = 9.0
        plan(arms, bad, posture("home", robot), learned)


def _blocked_query():
    """A committed arms query whose straight line collides: no planner can solve it
    without samples (an easy query lets PRM connect start and goal directly, with or
    without a sampler call depending on its threads' timing)."""
    query = next(q for q in load_queries()["queries"] if q["name"] == "arms-1")
    assert query["straight_line_blocked"] > 0.1
    return np.array(query["start"]), np.array(query["goal"])


def test_gradient_guided_samples_reach_rrtconnect_and_prm(arms, learned):
    start, goal = _blocked_query()
    for planner in ("GuidedRRTConnect", "PRM"):
        result = plan(arms, start, goal, learned, planner=planner, guided=True,
                      time_limit=math.inf, seed=1)
        assert result.solved and result.sampler_calls > 0, planner
        assert len(result.path) > 2  # the straight line is blocked


def test_guided_rrtconnect_plans_the_query_of_a_user_built_simple_setup(robot, arms,
                                                                         learned):
    """The planner reads start and goal from OMPL's ProblemDefinition, as OMPL's own
    planners do, here in a user's SimpleSetup and in ompl.tools.Benchmark."""
    from ompl import tools as ot

    start, goal = (arms.reduce(q) for q in _easy_query(robot))
    other = goal.copy()
    other[arms.names.index("r_elbow")] += 0.3
    assert learned.valid(other)
    ss = arms.simple_setup(learned)
    si = ss.getSpaceInformation()
    sampler = GradientGuidedSampler(learned, seed=0)
    planner = GuidedRRTConnect(si, arms, learned, sampler)
    ss.setPlanner(planner)
    for target in (goal, other):
        ss.setStartAndGoalStates(arms.to_state(start), arms.to_state(target))
        assert ss.solve(5.0) and ss.haveExactSolutionPath()
        path = arms.path_array(ss.getSolutionPath())
        np.testing.assert_allclose(arms.reduce(path[0]), start, atol=1e-12)
        np.testing.assert_allclose(arms.reduce(path[-1]), target, atol=1e-12)
    bench = ot.Benchmark(ss, "user")
    bench.addPlanner(planner)
    arms._keep += [ss, planner, bench]
    with silenced():
        bench.benchmark(ot.Request(5.0, 4096.0, 2, 0.05, False, False, False))
    ends = ss.getProblemDefinition().getSolutionPath()
    np.testing.assert_allclose(arms.to_array(ends.getState(ends.getStateCount() - 1)),
                               other, atol=1e-12)


def test_plan_validates_the_time_limit(robot, arms, learned):
    start, goal = _easy_query(robot)
    for bad in (0, -1.0, float("nan"), "5"):
        with pytest.raises(ValueError, match="time_limit"):
            plan(arms, start, goal, learned, time_limit=bad)
    result = plan(arms, start, goal, learned, time_limit=math.inf)
    assert result.solved
    assert result.seconds == pytest.approx(result.solve_time
                                           + result.simplification_time)
    assert 0 < result.solve_time and 0 <= result.simplification_time


def test_plan_holds_the_unplanned_joints_where_the_start_has_them(robot, arms, learned,
                                                                 checker):
    start, goal = _easy_query(robot)
    torso = robot.index("torso_pitch")
    start[torso] = goal[torso] = 0.3
    result = plan(arms, start, goal, learned, time_limit=5.0)
    assert result.solved
    np.testing.assert_allclose(result.path[:, torso], 0.3)
    np.testing.assert_allclose(result.path[0], start, atol=1e-9)
    assert arms.hold[torso] == 0.0  # the problem's own hold is left as it was
    goal[torso] = 0.1
    with pytest.raises(ValueError, match="goal holds torso_pitch at 0.1000 rad but the start"):
        plan(arms, start, goal, learned)


def test_guided_sampler_pushes_collided_samples_just_past_the_boundary(learned):
    sampler = GradientGuidedSampler(learned, seed=0)
    pushed, excess = 0, []
    for _ in range(300):
        x = sampler.uniform()
        if learned.valid(x):
            continue
        y, ok = sampler.push(x)
        pushed += 1
        if ok:
            excess.append(learned.gamma_q(learned.problem.full(y)).min() - learned.margin)
    assert pushed > 10 and len(excess) / pushed > 0.8
    assert min(excess) > 0 and np.median(excess) < 1.0  # just beyond the boundary


def test_lipschitz_bounds_dominate_the_gradients(boundary, robot):
    rng = np.random.default_rng(0)
    q = robot.sample(500, rng)
    _, grad = boundary.gamma_and_grad(q)
    L = global_lipschitz(boundary.weights, stage=boundary.stage)
    assert np.all(np.linalg.norm(grad, axis=2).max(axis=0) <= L + 1e-9)
    box = BoxLipschitz(boundary.weights, boundary.stage)
    ratios = []
    for _ in range(20):
        c = robot.sample(1, rng)[0]
        r = 0.05 * (robot.upper - robot.lower)
        u = rng.normal(size=29)
        u /= np.linalg.norm(u)
        bound = box(c - r, c + r, u)
        ratios.append(bound / L)  # both bound |dGamma/dq . u|; the box's is usually tighter
        inside = c + (rng.random((50, 29)) * 2 - 1) * r
        _, g = boundary.gamma_and_grad(inside)
        assert np.all(np.abs(g @ u) <= bound + 1e-9)
    assert np.median(ratios) < 0.5


def test_certified_intervals_hold_no_collided_posture(arms, learned):
    rng = np.random.default_rng(3)
    certifier = learned.certifier
    certifier.certified = []
    checked = certified_segments = 0
    while certified_segments < 20:
        a, b = arms.lower + rng.random((2, arms.dim)) * (arms.upper - arms.lower)
        b = a + 0.3 * (b - a)
        if not (learned.valid(a) and learned.valid(b)):
            continue
        certified_segments += certifier.segment_valid(a, b)
    for qa, qb in certifier.certified:
        t = np.linspace(0, 1, 25)[:, None]
        gamma = learned.boundary.gamma(qa + t * (qb - qa))[:, learned.rows]
        assert gamma.min() > learned.margin
        checked += 25
    certifier.certified = None
    assert checked > 100
    # How many network evaluations the certificates take against a check at the
    # problem's resolution depends on the networks' Lipschitz bounds (fewer for the
    # 50-30-10 networks, 1.16x as many for today's 96-48-24 arm networks on these
    # segments): a benchmark figure (docs/benchmarks/plan.md), not a test.
    assert certifier.gamma_evaluations > 0 and certifier.discrete_evaluations > 0


@pytest.mark.skipif(native.certifier() is None, reason="native kernel not built")
def test_native_certifier_agrees_with_numpy_and_never_passes_a_collided_posture(arms,
                                                                              learned):
    rng = np.random.default_rng(7)
    certifier = learned.certifier
    verdicts = {True: 0, False: 0}
    for _ in range(60):
        a = arms.lower + rng.random(arms.dim) * (arms.upper - arms.lower)
        if not learned.valid(a):
            continue
        b = np.clip(a + rng.normal(scale=0.3, size=arms.dim), arms.lower, arms.upper)
        ours = certifier.segment_valid(a, b)
        reference = certifier._segment_valid_numpy(a, arms.full(a), arms.full(b))
        assert ours == reference
        verdicts[ours] += 1
        if ours:  # densely: no posture of a certified segment is collided for Gamma
            t = np.linspace(0, 1, 200)[:, None]
            q = arms.full(a + t * (b - a))
            assert learned.boundary.gamma(q)[:, learned.rows].min() > learned.margin
    assert verdicts[True] > 5 and verdicts[False] > 5
    with pytest.raises(ValueError, match="NaN"):
        certifier.native(np.full(29, np.nan), np.zeros(29), *certifier._packed,
                         certifier._rows, 2.0, 1e-3)


def test_the_hybrid_checker_plans_near_contact_queries_the_learned_one_refuses(robot,
                                                                             checker):
    """Start and goal 1-3 cm from the body by the meshes: the meshes decide in Gamma's
    uncertain band, so the query is accepted and the path is free by the meshes."""
    from sca_gym.planners import HybridValidity

    queries = load_queries(os.path.join(os.path.dirname(models_folder()),
                                        "near_contact_queries.json"))
    query = next(q for q in queries["queries"] if q["name"] == "near-arms-1")
    arms = JointSpaceProblem(robot, "arms")
    learned, hybrid = LearnedValidity(arms), HybridValidity(arms, checker=checker)
    start, goal = np.array(query["start"]), np.array(query["goal"])
    assert not learned.valid(arms.reduce(start))  # refused by Gamma at its margin
    with pytest.raises(ValueError, match="start posture is in collision for the learned"):
        plan(arms, start, goal, learned)
    assert np.all(hybrid.lo < hybrid.hi)
    result = plan(arms, start, goal, hybrid, time_limit=math.inf)
    assert result.solved and hybrid.mesh_calls > 0
    assert verify_path(result.path, checker, 0.01, arms.submodels()).valid
    with pytest.raises(ValueError, match="NaN"):
        hybrid.valid(np.full(arms.dim, np.nan))
    with pytest.raises(ValueError, match="outside its limits"):
        hybrid.valid_exact(arms.upper + 1.0)
    with pytest.raises(ValueError, match="bands must be"):
        HybridValidity(arms, checker=checker, bands=(np.zeros(3), np.zeros(3)))


def test_verify_path_finds_a_planted_collision(robot, checker):
    home, crossed = posture("home", robot), posture("hands_crossed", robot)
    v = verify_path(np.array([home, crossed, home]), checker, resolution=0.05)
    assert not v.valid and v.collision[0] == 0
    assert {"l_hand", "r_hand", "l_forearm", "r_forearm"} & set(v.links)
    assert verify_path(np.array([home, home]), checker).valid
    with pytest.raises(ValueError, match=r"\(K, 29\)"):
        verify_path(np.zeros((3, 14)), checker)


def test_no_nanobind_leak_report_reaches_the_user():
    import subprocess
    import sys

    code = ("import numpy as np; from sca_gym.planners import JointSpaceProblem, plan; "
            "from sca_gym.postures import posture; from sca_gym import ICub; r = ICub(); "
            "p = JointSpaceProblem(r, 'arms'); a = posture('home', r); b = a.copy(); "
            "b[r.index('l_elbow')] += 0.3; print(plan(p, a, b, time_limit=2.0).solved)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("True")
    assert "leak" not in out.stderr


def test_repair_caps_the_margin_and_replans_colliding_stretches_on_meshes(robot, arms,
                                                                         boundary, checker):
    from sca_gym.planners import MeshValidity, plan_verified
    from sca_gym.planners.planning import plan as plan_fn
    from sca_gym.planners.verify import _replan_stretch

    start, goal = _easy_query(robot)
    repaired = plan_verified(arms, start, goal, checker, boundary, margin=1.0, attempts=2,
                             resolution=0.05, time_limit=5.0)
    assert repaired.valid and repaired.margins == [1.0] and repaired.segment_repairs == 0
    # A margin beyond the start's or goal's own Gamma is capped below it.
    probe = LearnedValidity(arms, boundary, 0.0)
    g = min(probe.gamma_q(start).min(), probe.gamma_q(goal).min())
    capped = plan_verified(arms, start, goal, checker, boundary, margin=g + 5.0,
                           attempts=1, resolution=0.05, time_limit=5.0)
    assert capped.margins == [pytest.approx(0.95 * g)]
    # A path through the hands-crossed collision: its stretch is re-planned on meshes.
    bad = np.array([start, posture("hands_crossed", robot), goal])
    v = verify_path(bad, checker, 0.05)
    fixed = _replan_stretch(arms, bad, v, MeshValidity(arms, checker), plan_fn, 20.0)
    assert fixed is not None and verify_path(fixed, checker, 0.05).valid
    np.testing.assert_allclose(fixed[0], start)
    np.testing.assert_allclose(fixed[-1], goal)
