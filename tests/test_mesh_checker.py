"""MeshChecker: reference postures, cascade vs brute force, independent distances."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sca_gym import COLLIDED, NEAR, MeshChecker, submodel
from sca_gym.geometry import load_link_geometry
from sca_gym.labels import LABEL_COLLIDED, LABEL_FREE, LABEL_NEAR
from sca_gym.postures import posture


def test_zero_posture_collides_forearm_or_hand_with_hip(robot, checker):
    q = robot.zero()
    assert checker.in_collision(q)
    d, pairs = checker.query(q)
    assert d[1] < COLLIDED  # submodel 2: left arm vs left leg
    assert d[5] < COLLIDED  # submodel 6: right arm vs right leg
    arm, leg = pairs[1]
    assert arm in ("l_forearm", "l_wrist_1", "l_hand") and leg.startswith("l_hip")
    links = checker.collided_links(q)
    assert set(pairs[1]) | set(pairs[5]) <= set(links) and links == sorted(links)
    with pytest.raises(ValueError, match="one posture"):
        checker.collided_links(np.stack([q, q]))


def test_relaxed_posture_is_free(robot, checker):
    q = posture("home", robot)
    assert not checker.in_collision(q)
    assert checker.distances(q).min() >= COLLIDED
    assert (checker.labels(q) != LABEL_COLLIDED).all()
    assert checker.collided_links(q) == []


def test_hands_through_each_other_collide_in_submodel_1_only(robot, checker):
    q = posture("hands_crossed", robot)
    d = checker.distances(q)
    assert d[0] == 0.0  # meshes overlap: FCL reports 0, never a negative depth
    assert (d[1:] >= COLLIDED).all()
    assert list(checker.labels(q)).count(LABEL_COLLIDED) == 1


def test_cascade_labels_and_distances_equal_brute_force(robot, checker):
    brute = MeshChecker(robot, cascade=False)
    q = robot.sample(10, np.random.default_rng(7))
    exact = brute.distances(q)
    np.testing.assert_array_equal(checker.labels(q), brute.labels(q))
    d = checker.distances(q)
    below = exact < checker.cutoff
    np.testing.assert_allclose(d[below], exact[below], atol=1e-9)
    # at or above the cutoff the cascade reports a valid lower bound above the cutoff
    assert (d[~below] >= checker.cutoff).all() and (d[~below] <= exact[~below] + 1e-9).all()
    exact_everywhere = MeshChecker(robot, cutoff=math.inf).distances(q[:8])
    np.testing.assert_allclose(exact_everywhere, exact[:8], atol=1e-9)


def test_labels_follow_the_thresholds(robot, checker):
    q = robot.sample(40, np.random.default_rng(11))
    d = MeshChecker(robot, cutoff=math.inf).distances(q)
    labels = checker.labels(q)
    assert (labels[d < COLLIDED] == LABEL_COLLIDED).all()
    assert (labels[(d >= COLLIDED) & (d < NEAR)] == LABEL_NEAR).all()
    assert (labels[d >= NEAR] == LABEL_FREE).all()
    np.testing.assert_array_equal(checker.in_collision(q), (d < COLLIDED).any(axis=1))
    np.testing.assert_array_equal(checker.is_near(q), (d < NEAR).any(axis=1))


def _surface_points(geometry, n: int, seed: int) -> np.ndarray:
    import trimesh

    points, _ = trimesh.sample.sample_surface(geometry.trimesh(), n, seed=seed)
    return np.vstack([points, geometry.vertices])


@pytest.mark.parametrize("link_a, link_b", [
    ("l_forearm", "r_forearm"), ("l_hand", "l_upper_leg"), ("r_hand", "chest"),
    ("l_lower_leg", "r_lower_leg"),
])
def test_mesh_distance_matches_dense_point_clouds(robot, checker, link_a, link_b):
    """An independent distance: nearest neighbours between dense surface samples
    (scipy KD-tree) can only over-estimate the exact distance, by less than 1 mm."""
    scene = checker.scene
    a, b = scene.index[link_a], scene.index[link_b]
    rng = np.random.default_rng(0)
    for q in robot.sample(4000, rng):
        scene.set_posture(q)
        if scene.lower_bounds(np.array([a]), np.array([b]))[0] > 0.04:
            continue
        if not 0.002 < scene.hull_distance(a, b) < 0.04:
            continue
        d = scene.mesh_distance(a, b)
        if 0.002 < d < 0.05:
            break
    else:
        pytest.fail(f"no posture with {link_a} and {link_b} 2-50 mm apart")
    geometry = load_link_geometry(robot)
    clouds = []
    for k, name in ((a, link_a), (b, link_b)):
        local = _surface_points(geometry[name], 300_000, seed=k)
        pose = scene.poses[k]
        clouds.append(local @ pose[:3, :3].T + pose[:3, 3])
    cloud_d, _ = cKDTree(clouds[1]).query(clouds[0], k=1, distance_upper_bound=d + 0.01)
    assert cloud_d.min() >= d - 1e-6
    assert cloud_d.min() - d < 1e-3


def test_hull_bounds_the_mesh_distance(robot, checker):
    scene = checker.scene
    ia, ib = checker._pairs[2]
    for q in robot.sample(5, np.random.default_rng(3)):
        scene.set_posture(q)
        spheres = scene.lower_bounds(ia, ib)
        for k in range(0, len(ia), 7):
            hull = scene.hull_distance(ia[k], ib[k])
            mesh = scene.mesh_distance(ia[k], ib[k])
            assert spheres[k] <= hull + 1e-9
            assert hull <= mesh


def test_vertex_bound_is_an_upper_bound_and_tight_on_always_near_pairs(robot, checker):
    """Two mesh vertices are never closer than the meshes: the bound that lets labels
    skip exact distances holds, and on the pairs that are always a little apart
    (shoulder vs upper arm, upper arm vs chest) it is within a few millimetres."""
    scene = checker.scene
    pairs = [("l_shoulder_1", "l_upper_arm"), ("l_upper_arm", "chest"),
             ("r_upper_arm", "chest"), ("l_hip_1", "l_upper_leg")]
    gaps = []
    for q in robot.sample(6, np.random.default_rng(8)):
        scene.set_posture(q)
        for a, b in pairs:
            ia, ib = scene.index[a], scene.index[b]
            mesh, upper = scene.mesh_distance(ia, ib), scene.vertex_bound(ia, ib)
            assert upper >= mesh - 1e-9
            if scene.hull_distance(ia, ib) >= 0.01:  # where the labels use it
                gaps.append(upper - mesh)
    assert gaps and np.median(gaps) < 0.005


def test_bad_input(robot, checker):
    with pytest.raises(ValueError, match="shape"):
        checker.distances(np.zeros(30))
    with pytest.raises(ValueError, match="NaN"):
        checker.in_collision(np.full(29, np.nan))
    q = robot.zero()
    q[robot.index("l_hip_roll")] = 3.0
    with pytest.raises(ValueError, match="l_hip_roll"):
        checker.labels(q)
    assert checker.distances(q, clip=True).shape == (10,)
    with pytest.raises(ValueError, match="unknown submodels"):
        checker.distances(robot.zero(), submodels=[11])
    with pytest.raises(ValueError, match="unknown submodels"):
        checker.distances(robot.zero(), submodels=["2"])
    assert checker.distances(robot.sample(3, 0), submodels=[1, 8]).shape == (3, 2)


def test_batch_kinematics_matches_pinocchio(robot):
    from sca_gym.batch_kinematics import BatchForwardKinematics

    q = robot.sample(50, np.random.default_rng(7))
    fk = BatchForwardKinematics(robot, robot.collision_links)
    ref = np.array([robot.fixed.link_poses(x, robot.collision_links) for x in q])
    np.testing.assert_allclose(fk.poses(q), ref, atol=1e-12)


def test_sphere_screen_gives_the_checkers_answer_where_it_decides(robot, checker):
    for k in (1, 4, 8):
        sm = submodel(k)
        q = np.tile(robot.zero(), (200, 1))
        rng = np.random.default_rng(k)
        q[:, sm.features] = robot.lower[sm.features] + rng.random((200, sm.dim)) * (
            robot.upper - robot.lower)[sm.features]
        bound, pair = checker.sphere_bounds(q, k)
        d, pairs = checker.query(q, [k])
        assert (bound <= d[:, 0] + 1e-12).all()  # a lower bound everywhere
        far = bound >= checker.cutoff
        np.testing.assert_allclose(bound[far], d[far, 0], rtol=0, atol=1e-12)
        names = checker.pairs[k]
        assert [names[i] for i in pair[far]] == [tuple(p[0]) for p, f in zip(pairs, far,
                                                                          strict=True) if f]


def test_pair_tables_bound_the_distance_and_keep_labels_exact(robot, tmp_path):
    """A pair moved by two joints gets a certified distance range from a grid of exact
    distances plus the Lipschitz slack; labels that use it equal brute force."""
    from sca_gym.io import read_npz, write_npz
    from sca_gym.pair_bounds import certify_pairs, load_tables
    from sca_gym.scene import CollisionScene

    summary = certify_pairs(robot, str(tmp_path), step=0.15, samples=6, progress=False)
    assert ["l_hip_1", "l_upper_leg"] in [t["pair"] for t in summary["pairs"]]
    path = str(tmp_path / "pair_bounds.npz")
    tables = load_tables(robot, path)
    scene = CollisionScene(robot)
    for q in robot.sample(15, np.random.default_rng(4)):
        scene.set_posture(q)
        for (a, b), table in tables.items():
            low, high = table.bounds(q)
            d = scene.mesh_distance(scene.index[a], scene.index[b])
            assert low - 1e-9 <= d <= high + 1e-9, (a, b)
    fast = MeshChecker(robot, tables=path)
    brute = MeshChecker(robot, cascade=False, tables=False)
    q = robot.sample(5, np.random.default_rng(6))
    np.testing.assert_array_equal(fast.labels(q), brute.labels(q))

    arrays = read_npz(path)
    arrays["model_hash"] = np.array("0" * 64)
    write_npz(path, **arrays)
    with pytest.raises(ValueError, match="certify-pairs"):
        MeshChecker(robot, tables=path)


def test_hand_geometries_envelope_the_hand_or_are_the_authors_palm_box(robot, checker):
    # hand-hull and hand-box contain the hand mesh, so their distances bound the exact
    # ones from below; the paper geometry's hands are the authors' 6.5 x 2.4 x 6.9 cm
    # palm boxes, a tenth of the hand's bounding box, and leave the fingers out.
    exact = load_link_geometry(robot)
    boxes = {g: load_link_geometry(robot, g) for g in ("hand-box", "paper")}
    for hand in ("l_hand", "r_hand"):
        palm = boxes["paper"][hand].vertices
        np.testing.assert_allclose(palm.max(0) - palm.min(0), [0.065, 0.024, 0.069],
                                   atol=1e-9)
        full = boxes["hand-box"][hand].vertices
        assert np.prod(np.ptp(palm, 0)) < 0.15 * np.prod(np.ptp(full, 0))
        assert np.all(palm.min(0) >= exact[hand].vertices.min(0) - 0.005)
        np.testing.assert_array_equal(boxes["paper"]["chest"].vertices, exact["chest"].vertices)
    rng = np.random.default_rng(5)
    sm = submodel(1)
    q = np.tile(robot.zero(), (40, 1))
    q[:, sm.features] = rng.uniform(robot.lower[sm.features], robot.upper[sm.features],
                                    (40, sm.dim))
    d_exact = checker.query(q, [1])[0][:, 0]
    for geometry in ("hand-hull", "hand-box"):
        d = MeshChecker(robot, geometry=geometry).query(q, [1])[0][:, 0]
        assert np.all(d <= d_exact + 1e-9)
    d_paper = MeshChecker(robot, geometry="paper").query(q, [1])[0][:, 0]
    assert np.any(d_paper > d_exact + 0.005)  # somewhere the fingers were the closest part
