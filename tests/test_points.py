"""Networks on point distances (method nn-points): the points, the points stage of the
fused kernels, its chain rule and bounds, and the model files."""

import json
import shutil

import numpy as np
import pytest

from sca_gym import SUBMODELS, Boundary, submodel
from sca_gym.boundary import native
from sca_gym.boundary.compiled import pack
from sca_gym.learning import Network
from sca_gym.learning.model import BoundaryModel, load_model, make_card
from sca_gym.learning.points_network import PointsNetwork
from sca_gym.link_points import PointDistances, limb_points

POINTS = (1, 2, 3)  # the submodels given networks on points here
#: how many segment (capsule-axis) pairs each of them reads besides its 24 point pairs
SEGMENTS = {1: 9, 2: 4, 3: 0}


def _network(inputs: int, rng: np.random.Generator) -> Network:
    widths = (inputs, 24, 16, 8, 2)
    pairs = list(zip(widths, widths[1:], strict=False))
    return Network([rng.normal(size=(o, i)) * 1.5 / np.sqrt(i) for i, o in pairs],
                   [rng.normal(size=o) * 0.5 for o in widths[1:]])


@pytest.fixture(scope="module")
def networks(robot):
    rng = np.random.default_rng(3)
    out = {}
    for sm in SUBMODELS:
        if not sm.learned:
            continue
        if sm.number not in POINTS:
            out[sm.number] = _network(sm.dim, rng)
            continue
        every = PointDistances.of_submodel(robot, sm.number).pairs
        pairs = every[rng.choice(len(every), 24, replace=False)]
        segments = np.array([(i, j) for i in range(3) for j in range(3)])
        segments = segments[rng.choice(9, SEGMENTS[sm.number], replace=False)]
        x = rng.random((500, sm.dim))
        out[sm.number] = PointsNetwork.scaled_on(
            _network(sm.dim + 24 + len(segments), rng), sm.number, pairs, x, robot,
            segments)
    return out


def _features(robot, k, q):
    sm = submodel(k)
    return robot.normalize(q)[..., sm.features]


def test_limb_points_are_frame_origins_midpoints_and_hand_box_corners(robot):
    """The 13 points of an arm at any posture: shoulder, elbow and wrist frame origins,
    the midpoints of upper arm and forearm, the hand mesh's bounding-box corners."""
    from sca_gym.geometry import load_link_geometry

    pts = limb_points(robot, "l", "arm")
    assert len(pts) == 13
    stage_points = PointDistances.of_submodel(robot, 2)
    q = robot.sample(4, 0)
    world = stage_points.points(robot, q)[:, :13]
    frames = ["l_upper_arm", "l_elbow_1", "l_forearm", "l_wrist_1", "l_hand"]
    hand = load_link_geometry(robot)["l_hand"].vertices
    for i, x in enumerate(q):
        poses = robot.fixed.link_poses(x, frames)
        o = poses[:, :3, 3]
        np.testing.assert_allclose(world[i, :3], o[[0, 1, 3]], atol=1e-9)
        np.testing.assert_allclose(world[i, 3], 0.5 * (o[0] + o[1]), atol=1e-9)
        np.testing.assert_allclose(world[i, 4], 0.5 * (o[2] + o[3]), atol=1e-9)
        local = (world[i, 5:] - o[4]) @ poses[4, :3, :3]  # in the hand frame
        np.testing.assert_allclose(local.min(0), hand.min(0), atol=1e-9)
        np.testing.assert_allclose(local.max(0), hand.max(0), atol=1e-9)


def test_segment_distance_is_the_least_distance_between_the_segments_points():
    """d(a0-a1, b0-b1) = min over s, t in [0, 1] of |a(s) - b(t)|, attained at the s, t
    it returns; a segment of length 0 is a point, parallel segments have a distance."""
    from sca_gym.link_points import segment_distances

    rng = np.random.default_rng(11)
    a0, a1, b0, b1 = rng.normal(size=(4, 300, 3))
    a1[::5] = a0[::5]  # points
    b1[1::5] = b0[1::5]
    b1[2::5] = b0[2::5] + 0.6 * (a1[2::5] - a0[2::5])  # parallel
    d, s, t = segment_distances(a0, a1, b0, b1)
    assert ((s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)).all()
    np.testing.assert_allclose(
        d, np.linalg.norm(a0 + s[:, None] * (a1 - a0) - b0 - t[:, None] * (b1 - b0), axis=1),
        atol=1e-12)
    grid = np.linspace(0, 1, 301)
    pa = a0[:, None] + grid[None, :, None] * (a1 - a0)[:, None]
    pb = b0[:, None] + grid[None, :, None] * (b1 - b0)[:, None]
    dense = np.linalg.norm(pa[:, :, None] - pb[:, None], axis=-1).min(axis=(1, 2))
    assert (d <= dense + 1e-12).all()
    step = (np.linalg.norm(a1 - a0, axis=1) + np.linalg.norm(b1 - b0, axis=1)) / 300
    assert (dense - d <= step).all()


def test_limb_segments_are_the_capsule_axes_of_the_link_meshes(robot):
    """Each segment runs along its mesh's longest extent, and every vertex projects
    onto it (between its ends)."""
    from sca_gym.geometry import load_link_geometry
    from sca_gym.link_points import limb_segments

    for side, kind in (("l", "arm"), ("r", "leg")):
        for seg in limb_segments(robot, side, kind):
            v = load_link_geometry(robot, links=[seg.frame])[seg.frame].vertices
            p0, p1 = np.array(seg.p0), np.array(seg.p1)
            axis = (p1 - p0) / np.linalg.norm(p1 - p0)
            t = (v - p0) @ axis
            assert t.min() > -1e-9 and t.max() < np.linalg.norm(p1 - p0) + 1e-9
            extent = np.ptp(v @ np.linalg.svd(v - v.mean(0), full_matrices=False)[2].T, axis=0)
            assert np.linalg.norm(p1 - p0) == pytest.approx(extent.max(), rel=1e-9)
            assert np.linalg.norm(p0) <= np.linalg.norm(p1)  # p0 nearer the frame


def test_gamma_is_the_points_network_on_its_features_and_at_the_mirror_posture(
        networks, robot):
    q = robot.sample(6, 1)
    for backend, dtype in (("numpy", np.float64), ("native", np.float64),
                           ("native", np.float32)):
        b = Boundary(networks, robot, backend=backend, dtype=dtype)
        assert b.stage is not None
        g = np.array([b.gamma(x.astype(dtype)) for x in q])
        np.testing.assert_allclose(g, b.gamma(q.astype(dtype)), atol=2e-4)
        tol = 1e-5 if dtype == np.float64 else 2e-3
        for k in POINTS:
            np.testing.assert_allclose(g[:, k - 1], networks[k].gamma(_features(robot, k, q)),
                                       atol=tol)
        for k in (5, 6):  # mirrored: the partner's network at M(q)
            partner = submodel(k).mirror_of
            want = networks[partner].gamma(_features(robot, partner, robot.mirror(q)))
            np.testing.assert_allclose(g[:, k - 1], want, atol=tol)


def test_gradient_is_central_finite_differences_and_the_native_kernel_agrees(
        networks, robot):
    numpy_b = Boundary(networks, robot, backend="numpy", dtype=np.float64)
    native_b = Boundary(networks, robot, dtype=np.float64)
    if native_b.kernel != "native C":
        pytest.skip("the native kernel was not built (no C compiler at install)")
    q = robot.sample(3, 2)
    g, grad = numpy_b.gamma_and_grad(q)
    eps = 1e-6
    for j in range(29):
        e = np.zeros(29)
        e[j] = eps
        fd = (numpy_b.gamma(q + e) - numpy_b.gamma(q - e)) / (2 * eps)
        np.testing.assert_allclose(grad[:, :, j], fd, atol=1e-6 * max(1.0, np.abs(fd).max()))
    for i, x in enumerate(q):
        g1, d1 = native_b.gamma_and_grad(x)
        np.testing.assert_allclose(g1, g[i], atol=1e-12)
        np.testing.assert_allclose(d1, grad[i], atol=1e-10)
        for k in range(10):  # joints a submodel does not vary get exact zeros
            unused = np.setdiff1d(np.arange(29), submodel(k + 1).features)
            assert (d1[k, unused] == 0).all() and (grad[i, k, unused] == 0).all()


def test_lever_bounds_bound_every_distance_rate(networks, robot):
    stage = Boundary(networks, robot, backend="numpy", dtype=np.float64).stage
    lever = stage.lever_bounds()
    assert lever.shape == (stage.size - 29, 29) and lever.max() < 1.5  # metres
    eps = 1e-6
    for x in robot.sample(20, 4):
        rate = np.empty_like(lever)
        for j in range(29):
            e = np.zeros(29)
            e[j] = eps
            rate[:, j] = (stage.z(x + e)[0, 29:] - stage.z(x - e)[0, 29:]) / (2 * eps)
        assert (np.abs(rate) <= lever + 1e-7).all()
        assert (lever[np.abs(rate) > 1e-9] > 0).all()


def test_rate_bounds_bound_every_distance_rate_and_acceleration(networks, robot):
    """Along any joint direction u: |d'| <= g and |d''| <= c + g^2 / d (the native
    certifier's linearisation of each distance along a segment)."""
    stage = Boundary(networks, robot, backend="numpy", dtype=np.float64).stage
    rng = np.random.default_rng(6)
    h, worst = 1e-3, 0.0
    for trial in range(40):
        u = rng.normal(size=29)
        if trial % 2:
            u[rng.random(29) < 0.7] = 0.0  # along a few joints only
        u /= np.linalg.norm(u)
        x = robot.sample(1, trial)[0]
        d = stage.z(x + np.array([-h, 0.0, h])[:, None] * u)[:, 29:]
        rate, accel = (d[2] - d[0]) / (2 * h), (d[2] - 2 * d[1] + d[0]) / h**2
        g, c = stage.rate_bounds(u)
        assert (np.abs(rate) <= g + 1e-6).all()
        bound = c + g**2 / d[1]
        assert (np.abs(accel) <= bound + 1e-4).all()
        worst = max(worst, float((np.abs(accel) / np.maximum(bound, 1e-12)).max()))
    assert worst > 0.05  # and not vacuous


def test_certificates_hold_along_the_segment(networks, robot):
    """The Lipschitz bound over a box exceeds every directional rate of Gamma inside
    it, and a segment the native certifier passes keeps every Gamma above the margin."""
    from planners.motion import BoxLipschitz

    b = Boundary(networks, robot, backend="numpy", dtype=np.float64)
    bound = BoxLipschitz(b.weights, b.stage)
    rng = np.random.default_rng(5)
    for _ in range(5):
        c = robot.sample(1, rng)[0]
        u = rng.normal(size=29)
        u /= np.linalg.norm(u)
        lo, hi = c - 0.02, c + 0.02
        L = bound(lo, hi, u)
        for x in lo + rng.random((20, 29)) * (hi - lo):
            rate = np.abs(b.gamma_and_grad(x)[1] @ u)
            assert (rate <= L + 1e-9).all()
    certify = native.certifier()
    if certify is None:
        pytest.skip("the native kernel was not built (no C compiler at install)")
    params, ints = pack(b.weights, b.stage)
    passed = 0
    for _ in range(30):
        q1 = robot.sample(1, rng)[0]
        q2 = q1 + rng.normal(size=29) * 0.05
        q2 = np.clip(q2, robot.lower, robot.upper)
        margin = float(np.min(b.gamma(q1))) - 1.0
        valid, _ = certify(q1, q2, params, ints, np.arange(10), margin, 1e-3)
        dense = b.gamma(q1 + np.linspace(0, 1, 400)[:, None] * (q2 - q1))
        if valid:
            passed += 1
            assert dense.min() > margin
    assert passed > 5
    # tight margins: a margin just above the segment's sampled minimum of one submodel
    # is never certified, one just below it mostly is (the pieces shrink towards it)
    tight = 0
    for _ in range(20):
        q1 = robot.sample(1, rng)[0]
        q2 = np.clip(q1 + rng.normal(size=29) * 0.1, robot.lower, robot.upper)
        low = b.gamma(q1 + np.linspace(0, 1, 2001)[:, None] * (q2 - q1)).min(axis=0)
        k = rng.integers(10)
        above = low - 0.5
        above[k] = low[k] + 1e-3
        assert not certify(q1, q2, params, ints, np.arange(10), above, 1e-5)[0]
        tight += certify(q1, q2, params, ints, np.arange(10), low - 0.02, 1e-5)[0]
    assert tight >= 15


def test_model_files_round_trip_and_boundary_load(networks, robot, tmp_path):
    from sca_gym.boundary.boundary import models_folder

    folder = tmp_path / "nn-points"
    shutil.copytree(models_folder(), folder)
    for k in POINTS:
        card = make_card(robot, k, 0.01, 0.05, "nn-points", networks[k])
        names = card["architecture"]["point_pairs"]
        assert len(names) == 24 + SEGMENTS[k]
        assert sum(":axis|" in n for n in names) == SEGMENTS[k]
        BoundaryModel(networks[k], card).save(str(folder))
    model = load_model(str(folder), 2, robot)
    assert model.method == "nn-points"
    x = np.random.default_rng(0).random((50, submodel(2).dim))
    np.testing.assert_allclose(model.gamma(x), networks[2].gamma(x))
    np.testing.assert_array_equal(model.network.segment_pairs, networks[2].segment_pairs)
    b = Boundary.load(str(folder), robot=robot)
    assert b.stage is not None and len(b.stage.outputs) == 5  # 1, 2, 3 and mirrored 5, 6
    q = robot.sample(2, 6)
    np.testing.assert_allclose(b.gamma(q)[:, 1], networks[2].gamma(_features(robot, 2, q)),
                               atol=1e-5)
    # a points network without its distances' scaling is refused, saying what is missing
    npz = dict(np.load(folder / "sm02.npz"))
    del npz["distance_lo"]
    np.savez(folder / "sm02.npz", **npz)
    card_path = folder / "sm02.json"
    card = json.loads(card_path.read_text())
    from sca_gym.learning.model import weights_hash

    card["weights_sha256"] = weights_hash(npz)
    card_path.write_text(json.dumps(card))
    with pytest.raises(ValueError, match="distance_lo"):
        load_model(str(folder), 2, robot)


def test_batch_and_torch_paths(networks, robot):
    q = robot.sample(300, 7).astype(np.float32)
    b = Boundary(networks, robot, dtype=np.float32)
    single = np.array([b.gamma(x) for x in q[:5]])
    np.testing.assert_allclose(b.gamma(q)[:5], single, atol=1e-4)
    # float64 batches run the native kernel posture by posture: numpy's batch, to 1e-12
    native64 = Boundary(networks, robot, dtype=np.float64)
    q64 = robot.sample(300, 9)
    np.testing.assert_allclose(native64.gamma(q64), Boundary(
        networks, robot, backend="numpy", dtype=np.float64).gamma(q64), atol=1e-12)
    assert Boundary(networks, robot).dtype == np.float32  # the default: the fast kernel
    # the torch backend's points stage (blocks of postures, one of them partial) is the
    # numpy one: Gamma, and the chain rule with its exact zeros
    pytest.importorskip("torch")
    from sca_gym.boundary import points_torch

    q64 = robot.sample(70, 8)
    g, grad = Boundary(networks, robot, backend="numpy", dtype=np.float64).gamma_and_grad(q64)
    block, points_torch.CPU_BLOCK = points_torch.CPU_BLOCK, 32
    try:
        tb = Boundary(networks, robot, backend="torch", dtype=np.float64)
    finally:
        points_torch.CPU_BLOCK = block
    tg, tgrad = tb.gamma_and_grad(q64)
    np.testing.assert_allclose(tg, g, atol=1e-12)
    np.testing.assert_allclose(tgrad, grad, atol=1e-10)
    assert ((tgrad == 0) == (grad == 0)).all()
    assert tb.gamma_and_grad(q64[:0])[1].shape == (0, 10, 29)


def test_points_sit_on_the_hands_that_collide_in_the_paper_geometry(robot, tmp_path):
    """In the ``paper`` geometry the hands are palm boxes: a points network of that
    ground truth reads the palm box's corners and axis, its card says so, and the model
    file and the fused kernel read the same points back; the legs are unchanged."""
    from sca_gym.boundary.boundary import models_folder
    from sca_gym.geometry import load_link_geometry
    from sca_gym.link_points import limb_segments

    palm = load_link_geometry(robot, "paper", links=["l_hand"])["l_hand"].vertices
    corners = np.array([p.local for p in limb_points(robot, "l", "arm", "paper")[5:]])
    np.testing.assert_allclose(corners.min(0), palm.min(0), atol=1e-12)
    np.testing.assert_allclose(corners.max(0), palm.max(0), atol=1e-12)
    mesh = np.array([p.local for p in limb_points(robot, "l", "arm")[5:]])
    assert (mesh.max(0) - mesh.min(0)).prod() > 5 * (palm.max(0) - palm.min(0)).prod()
    assert limb_points(robot, "l", "arm", "paper")[:5] == limb_points(robot, "l", "arm")[:5]
    assert limb_points(robot, "l", "leg", "paper") == limb_points(robot, "l", "leg")
    axis = limb_segments(robot, "l", "arm", "paper")[2]  # the hand's
    ends = np.array([axis.p0, axis.p1])
    assert ((palm.min(0) - 1e-9 <= ends) & (ends <= palm.max(0) + 1e-9)).all()
    # a network on the palm points, in a copy of the paper set
    rng = np.random.default_rng(5)
    pairs = PointDistances.of_submodel(robot, 2).pairs[:20]
    x = rng.random((400, submodel(2).dim))
    net = PointsNetwork.scaled_on(_network(submodel(2).dim + 21, rng), 2, pairs, x, robot,
                                  [(2, 2)], "paper")
    exact = PointsNetwork.scaled_on(net.network, 2, pairs, x, robot, [(2, 2)])
    assert not np.allclose(net.distances(x), exact.distances(x))
    folder = tmp_path / "nn-paper"
    shutil.copytree(models_folder(margin="paper"), folder)
    card = make_card(robot, 2, 0.001, 0.05, "nn-points", net)
    assert card["architecture"]["points_geometry"] == "paper"
    assert "points_geometry" not in make_card(robot, 2, 0.001, 0.05, "nn-points",
                                              exact)["architecture"]
    card["ground_truth"] = {"geometry": "paper"}
    BoundaryModel(net, card).save(str(folder))
    model = load_model(str(folder), 2, robot)
    assert model.network.geometry == "paper"
    np.testing.assert_allclose(model.gamma(x[:50]), net.gamma(x[:50]))
    b = Boundary.load(str(folder), robot=robot)
    q = robot.sample(3, 11)
    np.testing.assert_allclose(b.gamma(q)[:, 1], net.gamma(_features(robot, 2, q)), atol=1e-5)
