"""Faults fed to the public entry points: each must be a clear error, never a hang, a read
past an array, or a safety check silently switched off."""

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time

import gymnasium as gym
import numpy as np
import pytest
from sca_gym.planners import JointSpaceProblem, LearnedValidity, verify_path

import sca_gym
from sca_gym import Boundary, ICub, MeshChecker
from sca_gym.boundary import native
from sca_gym.boundary.boundary import models_folder
from sca_gym.dataset import DatasetConfig, generate_dataset
from sca_gym.dataset.generate import folder_lock
from sca_gym.ik import DifferentialIK, LearnedCollision, NoCollision, pickup
from sca_gym.labels import classify
from sca_gym.learning.model import load_model
from sca_gym.postures import posture
from sca_gym.qp import SOLVERS, make_solver
from sca_gym.submodels import submodel


@pytest.fixture(scope="module")
def fast(robot):
    return Boundary.load(robot=robot, backend="numba", dtype=np.float32)


@pytest.fixture(scope="module")
def standing(robot):
    return pickup.standing_configuration(robot)


def _in_forked_child(work, timeout: float = 60.0) -> int:
    """Run ``work()`` in a fork()ed child; its exit code (0: returned), or fail on a
    hang."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        code = 1
        try:
            work()
            code = 0
        finally:
            os._exit(code)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        time.sleep(0.05)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    pytest.fail("the forked child hung")


# -- 1. fork ------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_a_forked_child_evaluates_batches(robot, backend):
    b = Boundary.load(robot=robot, backend=backend, dtype=np.float32)
    q = robot.sample(5000, np.random.default_rng(0))
    expected = b.gamma(q)  # the parent's pool now has threads
    assert _in_forked_child(lambda: np.testing.assert_allclose(b.gamma(q), expected)) == 0


def test_a_forked_child_runs_the_learned_ik(robot, fast, standing):
    ik = DifferentialIK(robot, LearnedCollision(fast), solver="daqp")
    tasks = pickup.pickup_tasks(robot, standing, [0.12, -0.12, 0.05])
    expected = ik.solve(standing, tasks).q
    fast.gamma(robot.sample(5000, np.random.default_rng(1)))
    assert _in_forked_child(
        lambda: np.testing.assert_allclose(ik.solve(standing, tasks).q, expected)) == 0


# -- 2. reads past arrays ----------------------------------------------------------------
@pytest.mark.parametrize("size", [1, 17, 36])
def test_the_filter_refuses_a_posture_that_is_not_29_joints(fast, size):
    env = sca_gym.SafetyFilter(gym.make("sca_gym/ICubReach-v0"), fast)
    env.reset(seed=0)
    env.unwrapped.posture = lambda: np.zeros(size)
    with pytest.raises(ValueError, match=r"posture\(\) must return the 29 joint angles"):
        env.step(env.action_space.sample())
    env.close()


def test_the_filter_refuses_active_joints_it_cannot_index(fast):
    base = gym.make("sca_gym/ICubReach-v0")
    base.unwrapped.robot.active_joints = np.array([3, 40])
    with pytest.raises(ValueError, match="active_joints must be distinct indices"):
        sca_gym.SafetyFilter(base, fast)


@pytest.mark.skipif(native.entry() is None, reason="native kernel not built")
@pytest.mark.parametrize("where, value", [(6 + 10 + 3, 10**6), (6 + 10 + 3, -1), (6, 999),
                                          (1, 512), (2, 13), (-1, 12), (-3, 512)])
def test_native_entry_points_refuse_edited_packed_ints(fast, where, value):
    from sca_gym.boundary import _native

    params, ints = fast.packed
    bad = ints.copy()
    bad[where] = value
    q = posture("home", fast.robot).astype(np.float32)
    with pytest.raises((ValueError, TypeError), match="packed|sizes differ"):
        _native.gamma(q, params, bad, True)
    with pytest.raises((ValueError, TypeError), match="packed|sizes differ"):
        _native.gamma_batch(q[None], params, bad, np.empty((1, 10), np.float32))
    with pytest.raises((ValueError, TypeError), match="packed|sizes differ"):
        _native.Rows(params, bad, np.arange(29), 0.0, 0.1, False)
    with pytest.raises((ValueError, TypeError), match="packed|sizes differ"):
        _native.Kernel(params, bad)


@pytest.mark.skipif(native.entry() is None, reason="native kernel not built")
def test_a_bound_kernel_checks_its_packing_once_and_reads_its_own_copy(fast):
    """Kernel and Rows skip the per-call checks, so an edit of the caller's ints after
    they were made must not reach them."""
    from sca_gym.boundary import _native

    params, ints = fast.packed
    q = posture("home", fast.robot).astype(np.float32)
    want = _native.gamma(q, params, ints, True)
    mine = ints.copy()
    kernel = _native.Kernel(params, mine)
    rows = _native.Rows(params, mine, np.arange(29), 0.0, 0.1, False)
    mine[6 + 10 + 3] = 10**6  # past q: read, it would be out of bounds
    got = kernel(q, True)
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    assert kernel(q, False)[1] is None
    for other in (list(q), q[None], q.astype(np.int64)):  # Boundary's general path
        assert kernel(other, True) is NotImplemented
    assert np.array_equal(fast.gamma_and_grad(list(q))[1], want[1])
    assert np.array_equal(rows.rows(q)[0], -want[1].astype(np.float64))
    with pytest.raises(ValueError, match="NaN or inf"):
        kernel(np.full(29, np.nan, np.float32), True)
    with pytest.raises(ValueError, match=r"shape \(29,\)"):
        kernel(q[:5], True)
    with pytest.raises(TypeError, match="not initialised"):
        _native.Kernel.__new__(_native.Kernel)(q, True)


@pytest.mark.skipif(native.entry() is None, reason="native kernel not built")
def test_compiled_callers_get_an_error_status_for_an_edited_index(fast):
    from sca_gym.constraints import kernels

    params, ints = fast.packed
    bad = ints.copy()
    bad[6 + 10 + 3] = 10**6  # past q: the kernel must not read it
    q = posture("home", fast.robot)
    *_, finite = kernels()["rows_at"](q, params, bad, np.arange(29), 0.0, 0.1)
    assert not finite


# -- 3. NaN switches nothing off ---------------------------------------------------------
def test_the_learned_step_check_takes_whole_rounds_and_a_positive_tolerance(fast):
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="trial_rows must be a whole number >= 0"):
            LearnedCollision(fast, trial_rows=bad)
    for bad in (0.0, -0.5):
        with pytest.raises(ValueError, match="tolerance must be"):
            LearnedCollision(fast, tolerance=bad)


def test_nan_and_inf_parameters_are_refused(robot, fast):
    env = gym.make("sca_gym/ICubReach-v0")
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match="margin must be a finite number"):
            sca_gym.SafetyFilter(env, fast, margin=bad)
        with pytest.raises(ValueError, match="margin must be a finite number"):
            LearnedCollision(fast, margin=bad)
        with pytest.raises(ValueError, match="floor must be a finite number"):
            LearnedCollision(fast, floor=bad)
        with pytest.raises(ValueError, match="tolerance must be"):
            LearnedCollision(fast, tolerance=bad)
        with pytest.raises(ValueError, match="max_step must be"):
            DifferentialIK(robot, max_step=bad)
        arms = JointSpaceProblem(robot, "arms")
        with pytest.raises(ValueError, match="margin must be a finite number"):
            LearnedValidity(arms, fast, margin=bad)
        with pytest.raises(ValueError, match="resolution must be"):
            JointSpaceProblem(robot, "arms", resolution=bad)
    with pytest.raises(TypeError, match="margin must be a real number"):
        sca_gym.SafetyFilter(env, fast, margin="1")
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="max_step must be"):
            gym.make("sca_gym/ICubReach-v0", max_step=bad)
    with pytest.raises(ValueError, match="out of order|0 < collided <= near"):
        classify(np.array([0.02]), collided=0.05, near=0.01)
    with pytest.raises(ValueError, match="0 < collided <= near"):
        classify(np.array([0.02]), collided=float("nan"))
    env.close()


def test_the_mesh_checker_refuses_thresholds_it_cannot_answer(robot, checker):
    q = posture("home", robot)
    with pytest.raises(ValueError, match="out of order"):
        checker.query(q, levels=(0.03, 0.01))
    with pytest.raises(ValueError, match="finite"):
        checker.labels(q, collided=float("nan"))
    # above the 5 cm cutoff the pairs are those of lower bounds, not the closest ones
    with pytest.raises(ValueError, match="exceed the cutoff"):
        checker.collided_links(q, threshold=0.08)


@pytest.mark.parametrize("name", SOLVERS)
def test_a_non_finite_qp_row_is_an_error_never_a_free_step(name):
    n = 4
    H, g = 2 * np.eye(n), -2 * np.ones(n)
    C, d = np.ones((2, n)), np.array([0.1, np.nan])
    no_eq = (np.zeros((0, n)), np.zeros(0))
    lo, hi = -np.ones(n), np.ones(n)
    with pytest.raises(ValueError, match="QP constraint row 1 is not finite"):
        make_solver(name).solve(H, g, *no_eq, C, d, lo, hi)
    C[0, 2] = np.inf
    with pytest.raises(ValueError, match="QP constraint row 0 is not finite"):
        make_solver(name).solve(H, g, *no_eq, C, np.array([0.1, 0.1]), lo, hi)


def _model_copy(tmp_path, name="models"):
    folder = tmp_path / name
    shutil.copytree(models_folder(), folder)
    return str(folder)


def test_nan_weights_are_refused_and_never_reach_the_filter_or_the_ik(robot, tmp_path):
    from sca_gym.learning.model import weights_hash

    folder = _model_copy(tmp_path)
    npz = os.path.join(folder, "sm04.npz")
    arrays = dict(np.load(npz))
    arrays["W2"][0, 0] = np.nan
    np.savez(npz, **arrays)
    with pytest.raises(ValueError, match="SHA-256 differs"):
        Boundary.load(folder, robot=robot)
    # a card rewritten to match still cannot smuggle NaN weights in
    card = os.path.join(folder, "sm04.json")
    with open(card) as fh:
        data = json.load(fh)
    data["weights_sha256"] = weights_hash(arrays)
    with open(card, "w") as fh:
        json.dump(data, fh)
    with pytest.raises(ValueError, match="hold NaN or inf"):
        Boundary.load(folder, robot=robot)
    # the programmatic route: networks handed to Boundary directly
    from sca_gym.learning.network import Network

    model = load_model(models_folder(), 4, robot)
    w = [x.copy() for x in model.network.weights]
    w[0][0, 0] = np.nan
    boundary = Boundary.load(robot=robot)
    networks = {k: load_model(models_folder(), k, robot).network
                for k in set(boundary.sources.values())}
    networks[4] = Network(w, model.network.biases)
    with pytest.raises(ValueError, match="hold NaN or inf"):
        Boundary(networks, robot)


# -- 4. weights prove their integrity ----------------------------------------------------
def test_a_weights_file_copied_over_another_is_refused(robot, tmp_path):
    folder = _model_copy(tmp_path)
    shutil.copy(os.path.join(folder, "sm04.npz"), os.path.join(folder, "sm07.npz"))
    with pytest.raises(ValueError, match="sm07.npz is not the weights its card"):
        Boundary.load(folder, robot=robot)


def test_a_missing_model_is_an_error_unless_the_set_declares_the_mirror(robot, tmp_path):
    folder = _model_copy(tmp_path)
    os.remove(os.path.join(folder, "sm07.npz"))
    with pytest.raises(ValueError, match="no model for submodel 7"):
        Boundary.load(folder, robot=robot)
    os.remove(os.path.join(folder, "sm07.json"))
    with open(os.path.join(folder, "set.json")) as fh:
        info = json.load(fh)
    with open(os.path.join(folder, "set.json"), "w") as fh:
        json.dump({**info, "mirrored": [*info["mirrored"], 7]}, fh)
    b = Boundary.load(folder, robot=robot)
    assert b.sources[7] == 4 and b.sources[5] == 3


# -- 5. threads ----------------------------------------------------------------------------
def test_one_mesh_checker_shared_by_threads_gives_the_serial_results(robot, checker):
    q = robot.sample(80, np.random.default_rng(3))
    serial = checker.distances(q)
    out = np.empty_like(serial)

    def work(rows):
        for i in rows:
            out[i] = checker.distances(q[i])

    threads = [threading.Thread(target=work, args=(range(t, 80, 4),)) for t in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    np.testing.assert_array_equal(out, serial)


def test_an_ik_used_from_two_threads_at_once_refuses(robot, standing):
    inside, release = threading.Event(), threading.Event()

    class Blocking(NoCollision):
        def prepare(self, ik, joints):
            inside.set()
            release.wait(10)

    ik = DifferentialIK(robot, Blocking(), solver="daqp", iterations=1)
    tasks = pickup.pickup_tasks(robot, standing, [0.12, -0.12, 0.05])
    worker = threading.Thread(target=ik.solve, args=(standing, tasks))
    worker.start()
    assert inside.wait(10)
    try:
        with pytest.raises(RuntimeError, match="not thread-safe"):
            ik.solve(standing, tasks)
    finally:
        release.set()
        worker.join()
    assert ik.solve(standing, tasks).iterations == 1  # free again


# -- 7, 8. datasets --------------------------------------------------------------------------
def test_a_second_generator_on_the_same_folder_refuses(tmp_path):
    out = str(tmp_path / "ds")
    config = DatasetConfig(submodel=9, size=20, chunk_size=10, seed=0)
    with folder_lock(out):
        with pytest.raises(ValueError, match="another generator .* is writing"):
            generate_dataset(config, out)
    assert generate_dataset(config, out)["status"] == "complete"


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry))
    return out


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc")
def test_killing_the_generator_leaves_no_worker_behind(tmp_path):
    script = textwrap.dedent(f"""
        from sca_gym.dataset import DatasetConfig, generate_dataset
        generate_dataset(DatasetConfig(submodel=1, size=200000, chunk_size=2000, seed=5),
                         {str(tmp_path / 'ds')!r}, workers=2)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        workers: list[int] = []
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.5)
            # spawn's workers (and its resource tracker) are the parent's children
            workers = [p for p in _children(parent.pid)
                       if "spawn_main" in open(f"/proc/{p}/cmdline").read()]
        assert len(workers) == 2, "the workers did not start"
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(os.path.exists(f"/proc/{p}")
                                                  and _alive(p) for p in workers):
            time.sleep(0.2)
        assert not any(os.path.exists(f"/proc/{p}") and _alive(p) for p in workers)
    finally:
        if parent.poll() is None:
            parent.kill()


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


# -- 9, 10. model files ----------------------------------------------------------------------
def test_corrupt_weights_and_broken_cards_name_the_file(robot, tmp_path):
    folder = _model_copy(tmp_path)
    with open(os.path.join(folder, "sm02.npz"), "r+b") as fh:
        fh.truncate(100)
    with pytest.raises(ValueError, match=r"sm02\.npz: unreadable"):
        load_model(folder, 2, robot)
    card = os.path.join(folder, "sm03.json")
    with open(card) as fh:
        data = json.load(fh)
    del data["robot"]
    with open(card, "w") as fh:
        json.dump(data, fh)
    with pytest.raises(ValueError, match=r"sm03\.json: the model card lacks \['robot'\]"):
        load_model(folder, 3, robot)
    with open(card, "w") as fh:
        json.dump([1, 2], fh)
    with pytest.raises(ValueError, match="not an sca-gym model card"):
        load_model(folder, 3, robot)


# -- 11-17. clear errors ---------------------------------------------------------------------
def test_a_float16_action_is_filtered_like_its_float32_value(fast):
    results = []
    for dtype in (np.float16, np.float32):
        env = sca_gym.SafetyFilter(gym.make("sca_gym/ICubReach-v0"), fast)
        env.reset(seed=0)
        action = np.linspace(-1, 1, env.action_space.shape[0]).astype(dtype)
        results.append(env.action(action))
        env.close()
    np.testing.assert_allclose(results[0], results[1], atol=1e-3)


def test_verify_path_names_a_nan(robot, checker):
    path = np.array([posture("home", robot)] * 2)
    path[1, 20] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        verify_path(path, checker)
    with pytest.raises(ValueError, match="resolution must be"):
        verify_path(path[:1], checker, resolution=0.0)


def test_ik_parameters_and_failures_are_reported_in_words(robot):
    with pytest.raises(ValueError, match="max_step must be > 0"):
        DifferentialIK(robot, max_step=-1)
    with pytest.raises(ValueError, match="iterations must be a whole number"):
        DifferentialIK(robot, iterations=0)
    n = 3
    res = make_solver("daqp").solve(2 * np.eye(n), np.zeros(n), np.zeros((0, n)),
                                    np.zeros(0), np.ones((1, n)), np.array([-10.0]),
                                    -np.ones(n), np.ones(n))
    assert not res.ok and "infeasible" in res.status and "exitflag 1)" not in res.status


def test_unknown_joints_and_bool_submodels_are_refused(robot, checker):
    with pytest.raises(ValueError, match=r"unknown joint\(s\) \['nope'\]"):
        JointSpaceProblem(robot, ["nope"])
    with pytest.raises(ValueError, match="distinct joint names"):
        JointSpaceProblem(robot, ["l_elbow", "l_elbow"])
    for bad in (True, np.True_):
        with pytest.raises(ValueError, match="unknown submodel"):
            submodel(bad)
        with pytest.raises(ValueError, match="unknown submodels"):
            checker.distances(posture("home", robot), [bad])


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_boundary_inputs_must_be_real_numbers(robot, backend):
    b = Boundary.load(robot=robot, backend=backend)
    q = posture("home", robot)
    for bad in (q.astype(complex), q.astype(str), q.astype(object), q > 0):
        with pytest.raises(TypeError, match="must hold real numeric values"):
            b.gamma(bad)
        with pytest.raises(TypeError, match="must hold real numeric values"):
            b.gamma(np.stack([bad, bad]))
    np.testing.assert_allclose(b.gamma(q.astype(np.float32)), b.gamma(q), atol=1e-3)


def test_a_model_of_another_geometry_is_refused_by_the_exact_ground_truth(tmp_path):
    # Gamma learned on hands as boxes describes other link shapes than the meshes:
    # evaluating or pairing it with the exact checker must be an error, not a score.
    from sca_gym.learning import evaluate_model

    robot = ICub()
    src = models_folder("icub_v2_5", "1cm")
    for name in ("sm01.npz", "sm01.json"):
        shutil.copy(os.path.join(src, name), tmp_path / name)
    card = json.loads((tmp_path / "sm01.json").read_text())
    card["ground_truth"] = {"geometry": "hand-box", "collided_below_m": 0.01,
                            "sampling": "perturbation"}
    (tmp_path / "sm01.json").write_text(json.dumps(card))
    model = load_model(str(tmp_path), 1, robot)
    assert model.geometry == "hand-box"
    test = os.path.join(os.path.dirname(src), "testsets", "sm01-uniform.npz")
    with pytest.raises(ValueError, match="'hand-box' collision geometry"):
        evaluate_model(model, test)
    boundary = Boundary.load()
    assert boundary.geometry == "exact"
    boundary.cards[1] = card
    with pytest.raises(ValueError, match="different collision geometries"):
        boundary.geometry  # noqa: B018
    boundary.cards = {k: card for k in boundary.cards}
    with pytest.raises(ValueError, match="MeshChecker\\(geometry='hand-box'\\)"):
        boundary.check_truth(MeshChecker(robot))
