"""Gymnasium reaching envs in PyBullet and the learned SafetyFilter."""

import os
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from sca_gym.envs import ENVS
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sca_gym
from sca_gym.postures import posture


def test_envs_are_registered_on_import():
    for env_id in ENVS:
        assert env_id in gym.registry
    assert gym.spec("sca_gym/ICubReach-v0").max_episode_steps == 100


@pytest.mark.parametrize("env_id", ["sca_gym/ICubReach-v0", "sca_gym/ICubReachBimanualSafe-v0"])
def test_gymnasium_and_sb3_env_checkers_pass(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "human" runs headless here: no display
        check_env(env.unwrapped if env_id.endswith("Reach-v0") else env)
    sb3_check_env(env)
    env.close()


def test_spaces_and_seeding():
    env = gym.make("sca_gym/ICubReachBimanual-v0")
    assert env.action_space.dtype == np.float32 and env.action_space.shape == (17,)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=3)
        trace = [obs]
        for a in np.random.default_rng(0).uniform(-1, 1, (5, 17)).astype(np.float32):
            trace.append(env.step(a)[0])
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert env.observation_space.contains(runs[0][-1])
    env.close()


def _put(env, name):
    base = env.unwrapped
    base.robot.reset(posture(name, base.robot.model))


def test_cost_and_collided_links_come_from_pybullet_contacts():
    env = gym.make("sca_gym/ICubReach-v0", render_mode="rgb_array")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(17, dtype=np.float32))
    assert info["cost"] == 0.0 and info["collided_links"] == []
    _put(env, "hands_crossed")
    _, _, _, _, info = env.step(np.zeros(17, dtype=np.float32))
    assert info["cost"] == 1.0
    touched = {n for pair in info["collided_links"] for n in pair}
    assert touched & {"l_hand", "r_hand", "l_forearm", "r_forearm"}
    frame = env.render()
    red = (frame[..., 0] > 200) & (frame[..., 1] < 60) & (frame[..., 2] < 60)
    assert red.sum() > 50  # collided links drawn red
    env.close()


def _towards(env, goal):
    """Action moving the active joints straight at ``goal`` (full speed)."""
    base = env.unwrapped
    j = base.active_joints
    return np.clip((goal[j] - base.posture()[j]) / base.action_scale, -1, 1).astype(
        np.float32)


def test_filter_keeps_the_robot_out_of_the_collision_it_is_driven_into(boundary):
    """Driven straight at the hands-crossed collision. The arm-arm network (SM1) is the
    least accurate one at 1 cm, so the filter keeps Gamma >= m, the smallest margin at
    which no posture of SM1's collided held-out set (5000 uniform collided postures)
    passes as free. (The uniform set's 110 collided postures are too few to set it: with
    the 4.8M network none passes at m = 1, and the hands then meet at Gamma ~ 1.)"""
    from sca_gym.boundary.boundary import models_folder
    from sca_gym.learning import gamma_margin_rates

    collided = os.path.join(os.path.dirname(models_folder()), "testsets", "sm01-collided.npz")
    rates = gamma_margin_rates(boundary, 1, collided, [1.0, 2.0, 3.0, 5.0, 8.0])["rates"]
    assert all(r["rejected_free"] is None for r in rates)  # no free posture in that set
    margin = next(r["gamma_margin"] for r in rates if r["false_free"] == 0)
    goal = posture("hands_crossed", boundary.robot)
    plain = gym.make("sca_gym/ICubReach-v0")
    safe = sca_gym.SafetyFilter(gym.make("sca_gym/ICubReach-v0"), boundary, margin=margin)
    for env in (plain, safe):
        env.reset(seed=0)
    plain_cost = safe_cost = 0.0
    for _ in range(60):
        plain_cost += plain.step(_towards(plain, goal))[4]["cost"]
        _, _, _, _, info = safe.step(_towards(safe, goal))
        safe_cost += info["cost"]
        assert info["filter"]["status"] == "ok"
    assert plain_cost > 10 and safe_cost == 0
    assert info["filter"]["modified"] and info["filter"]["change"] > 0
    # the submodels the filter governs (submodel 8, leg vs leg, no active joint moves:
    # its Gamma stays what it is at home, below a margin of 8) end above every Gamma of
    # a collided posture of that set. (Not at the margin itself: pressed on, the rows'
    # right-hand side sits at its floor, reached 0.63 below the margin, and SM1 settles
    # ~1 below it; docs/accuracy-study.md, "The false-free target".)
    from sca_gym.dataset import load_dataset
    from sca_gym.dataset.sampler import submodel_postures
    from sca_gym.submodels import submodel

    data = load_dataset(collided)
    top = boundary.gamma(submodel_postures(boundary.robot, submodel(1), data.features))[:, 0]
    gamma = boundary.gamma(safe.unwrapped.posture())
    assert gamma[safe.controlled].min() > top.max()


def test_filter_stops_the_robot_when_its_qp_is_infeasible(boundary):
    env = sca_gym.SafetyFilter(gym.make("sca_gym/ICubReach-v0", max_step=1e-3), boundary)
    env.reset(seed=0)
    _put(env, "hands_crossed")  # in collision: no 1 mrad step raises Gamma by 1
    before = env.unwrapped.posture()
    _, _, _, _, info = env.step(np.ones(17, dtype=np.float32))
    assert info["filter"]["status"] == "fallback"
    np.testing.assert_array_equal(env.unwrapped.posture(), before)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(17, np.nan, dtype=np.float32))
    with pytest.raises(TypeError, match="posture"):
        sca_gym.SafetyFilter(gym.make("CartPole-v1"), boundary)


def test_a_submodel_no_active_joint_moves_is_left_out_of_the_filter():
    """The reaching envs never move the legs, so submodel 8 (leg vs leg) is constant: in
    the 3 cm set its Gamma is below -1 at the home posture (the legs rest closer than
    3 cm), a row 0 <= ln(Gamma + 1) no step can satisfy. Left in, it froze the robot."""
    safe = gym.make("sca_gym/ICubReachSafe-v0", boundary="3cm")
    filt = safe  # the outermost wrapper is gym.make's; find the filter
    while not isinstance(filt, sca_gym.SafetyFilter):
        filt = filt.env
    assert filt.controlled.tolist() == [k != 8 for k in range(1, 11)]
    safe.reset(seed=0)
    q = safe.unwrapped.posture()
    assert filt.boundary.gamma(q)[7] < -1
    a = np.random.default_rng(0).uniform(-1, 1, 17).astype(np.float32)
    _, _, _, _, info = safe.step(a)
    assert info["filter"]["status"] == "ok"
    assert np.abs(safe.unwrapped.posture() - q).max() > 1e-3
    with pytest.raises(TypeError, match="boundary"):
        sca_gym.SafetyFilter(gym.make("sca_gym/ICubReach-v0"), boundary=3)


def test_the_penalty_charges_what_the_collision_rows_change(boundary):
    """reward = the task's - penalty * |a_filtered - a_box|, a_box the action clipped to
    the joint limits: nothing where the rows are inactive, what they change elsewhere."""
    goal = posture("hands_crossed", boundary.robot)
    plain = sca_gym.SafetyFilter(gym.make("sca_gym/ICubReach-v0"), boundary)
    charged = sca_gym.SafetyFilter(gym.make("sca_gym/ICubReach-v0"), boundary, penalty=0.5)
    for env in (plain, charged):
        env.reset(seed=0)
    charged_steps = 0
    for _ in range(40):
        a = _towards(plain, goal)
        _, r0, _, _, i0 = plain.step(a)
        _, r1, _, _, i1 = charged.step(a)
        assert i0["filter"] == i1["filter"]
        assert r1 == pytest.approx(r0 - 0.5 * i1["filter"]["intervention"], abs=1e-12)
        if i1["filter"]["solver_status"] == "rows inactive":
            assert i1["filter"]["intervention"] == 0.0
        charged_steps += i1["filter"]["intervention"] > 0
    assert charged_steps > 5
    with pytest.raises(ValueError, match="penalty"):
        sca_gym.SafetyFilter(gym.make("sca_gym/ICubReach-v0"), boundary, penalty=-1.0)


def test_the_safe_envs_filter_is_the_chosen_one_unless_told():
    from sca_gym.envs.safe import SAFE_FILTER

    def filter_of(env):
        while not isinstance(env, sca_gym.SafetyFilter):
            env = env.env
        return env

    safe = filter_of(gym.make("sca_gym/ICubReachSafe-v0"))
    assert safe.boundary.margin == float(SAFE_FILTER["boundary"].rstrip("cm")) / 100
    assert safe.margin == SAFE_FILTER["margin"] and safe.penalty == SAFE_FILTER["penalty"]
    plain = filter_of(gym.make("sca_gym/ICubReachBimanualSafe-v0", boundary="1cm",
                               margin=0.0, penalty=0.0))
    assert (plain.boundary.margin, plain.margin, plain.penalty) == (0.01, 0.0, 0.0)
    goal = filter_of(gym.make("sca_gym/ICubReachGoalSafe-v0"))
    assert goal.penalty == 0.0  # HER relabels with compute_reward, the task's alone


def test_sb3_ppo_trains_on_the_safe_env():
    from stable_baselines3 import PPO

    env = gym.make("sca_gym/ICubReachSafe-v0")
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=128)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action)
    env.close()


def test_terminate_on_collision_ends_the_episode():
    env = gym.make("sca_gym/ICubReach-v0", terminate_on_collision=True)
    env.reset(seed=0)
    _put(env, "hands_crossed")
    _, _, terminated, truncated, info = env.step(np.zeros(17, dtype=np.float32))
    assert terminated and not truncated and info["cost"] == 1.0
    env.close()


def test_skipping_inactive_rows_gives_the_qp_solution(boundary):
    """The shortcut (no QP when the clipped action satisfies every row) is exact."""
    env = gym.make("sca_gym/ICubReach-v0")
    fast = sca_gym.SafetyFilter(env, boundary)
    full = sca_gym.SafetyFilter(env, boundary, skip_inactive=False)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    skipped = 0
    for _ in range(30):
        a = rng.uniform(-1, 1, 17).astype(np.float32)
        np.testing.assert_allclose(fast.action(a), full.action(a), atol=1e-5)
        skipped += fast.last_info["solver_status"] == "rows inactive"
        env.step(a)
    assert skipped > 0


def test_the_closed_form_one_row_step_is_the_qp_solution(boundary):
    """Where one row alone is violated, the closed-form step is DAQP's optimum over all
    rows; several violated rows still go to the QP."""
    env = gym.make("sca_gym/ICubReach-v0")
    fast = sca_gym.SafetyFilter(env, boundary)
    full = sca_gym.SafetyFilter(env, boundary, skip_inactive=False)
    rng = np.random.default_rng(4)
    modes = {}
    for episode in range(12):
        env.reset(seed=episode)
        if episode % 2:
            _put(env, "hands_crossed")  # deep in the rows: several of them violated
        for _ in range(25):
            a = rng.uniform(-1, 1, 17).astype(np.float32)
            got, want = fast.action(a), full.action(a)
            np.testing.assert_allclose(got, want, atol=1e-6)
            status = fast.last_info["solver_status"]
            modes[status] = modes.get(status, 0) + 1
            if status == "one row, closed form":
                assert fast.last_info["change"] == pytest.approx(
                    full.last_info["change"], abs=1e-6)
            env.step(got)
    assert modes.get("one row, closed form", 0) >= 5, modes
    assert modes.get("solved", 0) >= 1, modes  # the QP serves the rest


def test_overlapped_rows_are_the_next_postures_and_change_no_action(boundary):
    """With overlap, the rows of the posture a filtered step leads to are computed on the
    worker thread during the env's step: that posture is where the env goes (QP steps
    and shortcuts alike), and every observation is the one the inline filter gives."""
    runs = {}
    for overlap in (True, False):
        env = filt = sca_gym.SafetyFilter(gym.make("sca_gym/ICubReach-v0"), boundary,
                                          overlap=overlap)
        assert filt.overlap is overlap
        env.reset(seed=3)
        _put(env.unwrapped, "hands_crossed")  # QP steps as well as skipped ones
        rng = np.random.default_rng(3)
        obs, statuses = [], set()
        for _ in range(60):
            o, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, 17))
            obs.append(o)
            statuses.add(info["filter"]["solver_status"])
            assert np.array_equal(filt._next, env.unwrapped.posture())
            if terminated or truncated:
                env.reset()
        runs[overlap] = np.array(obs), filt.rows.worker_jobs, statuses
    np.testing.assert_array_equal(runs[True][0], runs[False][0])
    assert len(runs[True][2]) > 1  # shortcuts and QP steps
    assert runs[False][1] == 0  # (whether the worker picks a job up in time depends on the
    # machine's load; the caller computes any it has not, so nothing here waits on it)
    # kwargs of the safe envs, a Boundary object among them (gym.make deep-copies its spec)
    env = gym.make("sca_gym/ICubReachSafe-v0", boundary=boundary, overlap=False)
    assert env.spec is not None
    while not isinstance(env, sca_gym.SafetyFilter):
        env = env.env
    assert not env.overlap and env.boundary is boundary


def test_compiled_filter_step_matches_the_numpy_path(robot):
    """The default filter evaluates Gamma inside its compiled step (float32 kernel); a
    numpy-backend Boundary goes through the same terms from Python. Same actions."""
    boundary = sca_gym.Boundary.load(robot=robot, backend="numpy")
    env = gym.make("sca_gym/ICubReach-v0")
    compiled = sca_gym.SafetyFilter(env)
    plain = sca_gym.SafetyFilter(env, boundary)
    assert compiled.boundary.packed is not None and boundary.packed is None
    env.reset(seed=1)
    _put(env, "hands_crossed")  # near and in collision: QP steps as well as skipped ones
    rng = np.random.default_rng(1)
    statuses = set()
    for i in range(20):
        a = rng.uniform(-1, 1, 17)
        a = a.tolist() if i % 3 == 0 else a.astype(np.float32 if i % 3 == 1 else np.float64)
        fa = compiled.action(a)
        assert fa.dtype == env.action_space.dtype and fa.shape == (17,)
        np.testing.assert_allclose(fa, plain.action(a), atol=1e-3)
        assert compiled.last_info["status"] == plain.last_info["status"]
        assert compiled.last_info["min_gamma"] == pytest.approx(
            plain.last_info["min_gamma"], abs=1e-3)
        statuses.add(compiled.last_info["solver_status"])
    assert "rows inactive" in statuses and len(statuses) > 1


def test_render_shows_the_targets_without_touching_physics_or_cost():
    import pybullet

    env = gym.make("sca_gym/ICubReachBimanual-v0", render_mode="rgb_array")
    obs, info = env.reset(seed=3)
    sim = env.unwrapped.robot.sim
    contacts = sim.self_contacts()
    frame = env.render()
    assert set(sim.markers) == {"target0", "target1"}
    for i, body in enumerate(sim.markers.values()):
        position = pybullet.getBasePositionAndOrientation(body, physicsClientId=sim.client)[0]
        np.testing.assert_allclose(position, env.unwrapped.task.targets[i], atol=1e-6)
        assert pybullet.getCollisionShapeData(body, -1, physicsClientId=sim.client) == ()
    assert sim.self_contacts() == contacts
    green = (frame[..., 1] > 150) & (frame[..., 0] < 80) & (frame[..., 2] < 100)
    assert green.sum() > 20  # the spheres are in the picture
    obs2, info2 = env.reset(seed=3)
    np.testing.assert_array_equal(obs, obs2)
    assert info2["cost"] == info["cost"]
    env.render()  # markers move with the new targets, none is added
    assert len(sim.markers) == 2
    env.close()


@pytest.mark.parametrize("env_id", ["sca_gym/ICubReachGoal-v0",
                                    "sca_gym/ICubReachBimanualGoal-v0",
                                    "sca_gym/ICubReachGoalSafe-v0"])
def test_goal_conditioned_envs_pass_both_checkers_and_reward_consistently(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped)
        # SB3's checker calls compute_reward on the object it is given, which
        # gymnasium 1.x wrappers (TimeLimit) no longer forward: give it the env itself
        inner = env.env
        while not hasattr(inner, "compute_reward"):
            inner = inner.env
        sb3_check_env(inner)
    obs, _ = env.reset(seed=1)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    base = env.unwrapped
    for _ in range(3):
        obs, reward, terminated, _, info = env.step(env.action_space.sample())
        assert reward == pytest.approx(base.compute_reward(obs["achieved_goal"],
                                                           obs["desired_goal"], info),
                                       abs=1e-5)
    # vectorised over a batch, as HER relabels
    a = np.stack([obs["achieved_goal"]] * 4)
    d = np.stack([obs["desired_goal"], obs["achieved_goal"], obs["desired_goal"],
                  obs["achieved_goal"]])
    r = base.compute_reward(a, d, [info] * 4)
    assert r.shape == (4,) and r[1] == 0.0 and r[0] == pytest.approx(reward, abs=1e-5)
    env.close()


def test_sac_with_her_trains_on_the_goal_env():
    from stable_baselines3 import SAC, HerReplayBuffer

    env = gym.make("sca_gym/ICubReachGoal-v0")
    model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
                replay_buffer_kwargs={"n_sampled_goal": 4,
                                      "goal_selection_strategy": "future"},
                learning_starts=100, batch_size=32, seed=0, verbose=0)
    model.learn(300)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)
    assert model.replay_buffer.size() > 0
    env.close()


def test_the_training_example_logs_evaluations_and_saves_the_model(tmp_path):
    import json
    import runpy

    train = runpy.run_path(str(Path(__file__).parents[1] / "examples" / "train.py"))
    report = train["main"](["--algo", "sac", "--env", "sca_gym/ICubReachSafe-v0",
                            "--timesteps", "300", "--eval-freq", "150", "--eval-episodes",
                            "1", "--n-envs", "2", "--out", str(tmp_path), "--no-progress"])
    curve = json.loads((tmp_path / "curve.json").read_text())
    assert [c["timesteps"] for c in curve][:2] == [150, 300]
    assert {"success_rate", "return", "collision_steps_per_episode"} <= set(curve[0])
    assert (tmp_path / "model.zip").exists() and (tmp_path / "eval.json").exists()
    header = (tmp_path / "progress.csv").read_text().splitlines()[0]
    assert "eval/success_rate" in header and "eval/cost_steps" in header
    assert report["n_envs"] == 2
    again = train["main"](["--algo", "sac", "--env", "sca_gym/ICubReachSafe-v0",
                           "--eval-episodes", "1", "--evaluate", str(tmp_path / "model.zip")])
    assert again["eval"] == {k: v for k, v in report["eval"].items() if k != "timesteps"}
    assert (tmp_path / "eval-ICubReachSafe-v0.json").exists()
    with pytest.raises(SystemExit):  # --env-kwargs must be a JSON object
        train["main"](["--env-kwargs", "[1]", "--evaluate", str(tmp_path / "model.zip")])


def test_the_filters_margin_is_the_one_its_rows_keep(boundary):
    # margin is the rows' own: set after construction, the next step keeps the new one
    env = sca_gym.SafetyFilter(gym.make("sca_gym/ICubReach-v0"), boundary)
    env.reset(seed=0)
    q = env.unwrapped.posture()
    d0 = env._rows(q)[1]
    env.margin = 2.0
    assert env.margin == 2.0
    np.testing.assert_allclose(env._rows(q)[1], np.log(np.maximum(np.exp(d0) - 2.0,
                                                                  np.exp(-1.0))), atol=1e-9)
    with pytest.raises(ValueError, match="margin"):
        env.margin = float("nan")


def test_a_margin_per_submodel_is_the_scalar_margin_where_they_agree(boundary):
    """margin={k: m} moves each row's d = ln(Gamma_k - m_k + 1) inside the compiled step;
    with every submodel at m it is the scalar margin m, step by step."""
    goal = posture("hands_crossed", boundary.robot)
    env = gym.make("sca_gym/ICubReach-v0")
    scalar = sca_gym.SafetyFilter(env, boundary, margin=2.0)
    mapped = sca_gym.SafetyFilter(env, boundary, margin={k: 2.0 for k in range(1, 11)})
    assert mapped.margin == {k: 2.0 for k in range(1, 11)}
    env.reset(seed=0)
    modified = 0
    for _ in range(40):
        a = _towards(env, goal)
        np.testing.assert_allclose(mapped.action(a), scalar.action(a), atol=1e-6)
        modified += scalar.last_info["modified"]
        env.step(scalar.action(a))
    assert modified > 5
    one = sca_gym.SafetyFilter(env, boundary, margin={1: 50.0})  # the arm-arm row alone
    one.action(_towards(env, goal))
    assert one.last_info["solver_status"] != "rows inactive"
    with pytest.raises(ValueError, match="submodel 11"):
        sca_gym.SafetyFilter(env, boundary, margin={11: 1.0})
    with pytest.raises(ValueError, match="margin of submodel 4"):
        sca_gym.SafetyFilter(env, boundary, margin={4: float("nan")})


def test_self_contacts_are_the_non_adjacent_ones_of_an_unfiltered_query(robot):
    # The sim filters adjacent pairs out of PyBullet's broad phase (to skip their
    # narrow phase); a client without that filter finds the same non-adjacent contacts.
    # Points PyBullet reports apart (contactDistance > 0, within its contact threshold)
    # are not contacts.
    import pybullet

    from sca_gym.sim import ICubSim

    sim = ICubSim(robot)
    raw = pybullet.connect(pybullet.DIRECT)
    body = pybullet.loadURDF(robot.resolved_urdf(), useFixedBase=True,
                             flags=pybullet.URDF_MERGE_FIXED_LINKS
                             | pybullet.URDF_USE_SELF_COLLISION, physicsClientId=raw)
    rng = np.random.default_rng(5)
    touching = apart = 0
    try:
        for _ in range(60):
            q = robot.lower + rng.random(robot.n_joints) * (robot.upper - robot.lower)
            sim.set_posture(q)
            for j, v in zip(sim.joints, q, strict=True):
                pybullet.resetJointState(body, int(j), float(v), physicsClientId=raw)
            pybullet.performCollisionDetection(physicsClientId=raw)
            points = pybullet.getContactPoints(body, body, physicsClientId=raw)
            pairs = {tuple(sorted((p[3], p[4]))) for p in points if p[8] <= 0.0}
            apart += any(p[8] > 0.0 and p[3] != p[4]
                         and tuple(sorted((p[3], p[4]))) not in sim._adjacent for p in points)
            expected = sorted({tuple(sorted((sim.link_names[a], sim.link_names[b])))
                               for a, b in pairs if a != b and (a, b) not in sim._adjacent})
            assert sim.self_contacts() == expected
            touching += bool(expected)
    finally:
        pybullet.disconnect(raw)
        sim.close()
    assert touching >= 5  # the postures exercise contacts, not only free space
    assert apart >= 1  # and points PyBullet reports apart
