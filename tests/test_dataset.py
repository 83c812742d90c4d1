"""Datasets (paper Section IV-A): quotas, exact labels, resumability, backends, errors."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from sca_gym import ICub, submodel
from sca_gym.dataset import DatasetConfig, generate_dataset, load_dataset, pack_dataset
from sca_gym.dataset.store import chunk_path

SMALL = DatasetConfig(submodel=1, size=300, chunk_size=100, seed=3)
QUIET = {"log": lambda msg: None}


def _postures(robot: ICub, k: int, features: np.ndarray) -> np.ndarray:
    sm = submodel(k)
    q = np.tile(robot.zero(), (len(features), 1))
    q[:, sm.features] = robot.lower[sm.features] + features.astype(np.float64) * (
        robot.upper - robot.lower)[sm.features]
    return q


def _same(a, b) -> None:
    for k in ("features", "label", "distance", "pair", "bucket", "source"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("ref") / "sm1")
    generate_dataset(SMALL, out, **QUIET)
    return load_dataset(out)


def test_quotas_and_thresholds_hold(reference, checker, robot):
    data = reference
    assert len(data) == 300
    assert np.bincount(data.bucket, minlength=3).tolist() == [150, 105, 45]
    # bucket definitions: collided d < 1 cm; near 1-5 cm; free anything >= 1 cm
    assert (data.distance[data.bucket == 0] < 0.01).all()
    near = data.distance[data.bucket == 1]
    assert ((near >= 0.01) & (near < 0.05)).all()
    assert (data.distance[data.bucket == 2] >= 0.01).all()
    assert (data.source[data.bucket == 2] == 0).all()  # free: uniform proposals only
    # labels and distances re-checked with an independent MeshChecker query
    d, pairs = checker.query(_postures(robot, 1, data.features), [1])
    exact = d[:, 0] < 0.05
    np.testing.assert_allclose(data.distance[exact], d[exact, 0], atol=1e-6)
    assert (d[~exact, 0] >= 0.05).all() and (data.distance[~exact] >= 0.05).all()
    names = [tuple(p) for p in data.manifest["pairs"]]
    assert [names[i] for i in data.pair[exact]] == [tuple(pairs[i][0]) for i in
                                                     np.flatnonzero(exact)]
    assert data.manifest["counts"] == {"collided": 150, "near": int((data.label == 1).sum()),
                                       "free": int((data.label == 2).sum())}
    assert data.manifest["robot"]["hash"] == robot.model_hash


def test_uniform_dataset_keeps_every_sample(tmp_path, checker, robot):
    config = DatasetConfig(submodel=4, size=120, chunk_size=60, ratios=None, quantize=8)
    generate_dataset(config, str(tmp_path / "u"), **QUIET)
    data = load_dataset(str(tmp_path / "u"))
    assert len(data) == 120 and (data.source == 0).all()
    codes = data.features * 256 - 0.5
    np.testing.assert_array_equal(codes, np.round(codes))  # on the 8-bit grid
    d = checker.distances(_postures(robot, 4, data.features), [4])[:, 0]
    np.testing.assert_array_equal(data.label, np.where(d < 0.01, 0, np.where(d < 0.05, 1, 2)))
    # packing keeps features, labels and whole-micrometre distances exactly
    pack_dataset(data, str(tmp_path / "u.npz"))
    packed = load_dataset(str(tmp_path / "u.npz"))
    np.testing.assert_array_equal(packed.features, data.features)
    np.testing.assert_array_equal(packed.label, data.label)
    assert np.abs(packed.distance - data.distance)[data.distance < 0.05].max() < 1.01e-6


def test_resume_after_lost_and_corrupt_chunks_gives_same_dataset(tmp_path, reference):
    out = str(tmp_path / "sm1")
    generate_dataset(SMALL, out, **QUIET)
    os.remove(chunk_path(out, 1))  # as if killed before chunk 1 was written
    with open(chunk_path(out, 2), "r+b") as fh:  # flip bytes inside chunk 2
        fh.seek(200)
        fh.write(b"\x00" * 64)
    with pytest.raises(ValueError, match="chunks missing|unreadable|checksum"):
        load_dataset(out)
    messages = []
    generate_dataset(SMALL, out, log=messages.append)
    assert any("chunk 2 is corrupt" in m for m in messages)
    assert os.path.exists(chunk_path(out, 2) + ".corrupt")  # kept for inspection
    _same(load_dataset(out), reference)


def test_killed_run_resumes_with_the_same_command(tmp_path):
    out = str(tmp_path / "sm9")
    cmd = [sys.executable, "-m", "sca_gym.cli", "dataset", "--submodel", "9", "--size",
           "600", "--chunk-size", "100", "--workers", "1", "--out", out, "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not os.path.exists(chunk_path(out, 0)) and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    written = [i for i in range(6) if os.path.exists(chunk_path(out, i))]
    assert 0 in written and len(written) < 6
    with pytest.raises(ValueError, match="incomplete|did not finish"):
        load_dataset(out)
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    resumed = load_dataset(out)
    full = str(tmp_path / "full")
    config = DatasetConfig(submodel=9, size=600, chunk_size=100)
    generate_dataset(config, full, **QUIET)
    _same(resumed, load_dataset(full))


def test_workers_and_ray_give_identical_records(tmp_path, reference):
    generate_dataset(SMALL, str(tmp_path / "two"), workers=2, **QUIET)
    _same(load_dataset(str(tmp_path / "two")), reference)
    import ray  # the cluster extra, installed by make test
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        generate_dataset(SMALL, str(tmp_path / "ray"), backend="ray", **QUIET)
    finally:
        ray.shutdown()
    _same(load_dataset(str(tmp_path / "ray")), reference)


def test_bad_input_is_refused_and_nothing_is_lost(tmp_path, reference):
    with pytest.raises(ValueError, match="unknown submodel 11"):
        DatasetConfig(submodel=11, size=10)
    for size in (0, -5):
        with pytest.raises(ValueError, match="size must be a positive"):
            DatasetConfig(submodel=1, size=size)
    with pytest.raises(ValueError, match="ratios"):
        DatasetConfig(submodel=1, size=10, ratios=(0.5, 0.5, 0.5))
    out = str(tmp_path / "sm1")
    generate_dataset(SMALL, out, **QUIET)
    before = {p: open(os.path.join(out, "chunks", p), "rb").read()
              for p in os.listdir(os.path.join(out, "chunks"))}
    other = DatasetConfig(submodel=1, size=300, chunk_size=100, seed=4)
    with pytest.raises(ValueError, match=r"another configuration \(seed: 3 != 4\)"):
        generate_dataset(other, out, **QUIET)
    after = {p: open(os.path.join(out, "chunks", p), "rb").read()
             for p in os.listdir(os.path.join(out, "chunks"))}
    assert before == after
    _same(load_dataset(out), reference)
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("mine")
    with pytest.raises(ValueError, match="not empty and holds no dataset"):
        generate_dataset(SMALL, str(tmp_path / "notes"), **QUIET)
    assert (tmp_path / "notes" / "todo.txt").read_text() == "mine"
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if not os.access(locked, os.W_OK):  # root ignores permissions
            with pytest.raises(ValueError, match="cannot"):
                generate_dataset(SMALL, str(locked / "ds"), **QUIET)
    finally:
        locked.chmod(0o700)
    with pytest.raises(ValueError, match="no manifest"):
        load_dataset(str(tmp_path / "notes"))
    (tmp_path / "notes" / "manifest.json").write_text('{"format": "sca-gym-data')  # cut
    with pytest.raises(ValueError, match="cannot be read.*not a readable dataset manifest"):
        load_dataset(str(tmp_path / "notes"))
    with pytest.raises(ValueError, match="unknown backend"):
        generate_dataset(SMALL, str(tmp_path / "x"), backend="spark", **QUIET)


def test_a_corrupt_compressed_file_is_a_clear_error_wherever_the_bytes_flip(tmp_path):
    """Zeroed bytes in a compressed npz break either its CRC or the deflate stream
    itself (zlib.error); both must come out as ValueError, never as a zlib crash."""
    from sca_gym.io import read_npz

    rng = np.random.default_rng(0)
    clean = tmp_path / "clean.npz"
    np.savez_compressed(clean, a=rng.random(4000), b=rng.integers(0, 9, 4000))
    raw = clean.read_bytes()
    for offset in range(80, len(raw) - 200, max(1, len(raw) // 40)):
        bad = tmp_path / f"bad{offset}.npz"
        bad.write_bytes(raw[:offset] + b"\x00" * 64 + raw[offset + 64:])
        with pytest.raises(ValueError, match="unreadable|checksum"):
            read_npz(str(bad))


def test_a_dataset_grows_to_the_larger_dataset_of_the_same_seed(tmp_path, reference):
    # Chunk i depends on the seed and i only: the 300-record dataset grown to 500 keeps
    # its three chunks and equals the 500-record dataset generated from scratch.
    out = str(tmp_path / "grown")
    generate_dataset(SMALL, out, **QUIET)
    kept = os.path.getmtime(chunk_path(out, 0))
    big = DatasetConfig(**{**SMALL.to_dict(), "size": 500})
    generate_dataset(big, out, **QUIET)
    grown = load_dataset(out)
    assert os.path.getmtime(chunk_path(out, 0)) == kept
    assert grown.manifest["grown_from"][0]["size"] == 300
    fresh = str(tmp_path / "fresh")
    generate_dataset(big, fresh, **QUIET)
    _same(grown, load_dataset(fresh))
    _same(reference, type(reference)(**{k: getattr(grown, k)[:300] for k in
                                        ("features", "label", "distance", "pair", "bucket",
                                         "source")}, manifest=reference.manifest))
    with pytest.raises(ValueError, match="grow but not shrink"):
        generate_dataset(SMALL, out, **QUIET)
    odd = str(tmp_path / "odd")
    generate_dataset(DatasetConfig(**{**SMALL.to_dict(), "size": 250}), odd, **QUIET)
    with pytest.raises(ValueError, match="partial chunk"):
        generate_dataset(big, odd, **QUIET)


@pytest.fixture(scope="module")
def pickup_anchors(robot):
    from sca_gym.dataset.anchors import anchor_features
    from sca_gym.ik import pickup

    q = pickup.pickup_postures(robot, pickup.sample_boxes(3, 1))
    return q, anchor_features(robot, submodel(2), q)  # left arm vs left leg


def test_a_dataset_around_anchors_is_drawn_near_them_and_resumes(tmp_path, pickup_anchors):
    from sca_gym.dataset.anchors import digest

    q, anchors = pickup_anchors
    assert q.shape == (45, 29) and anchors.shape == (45, 16)  # 3 boxes x 15 iterates
    plain = DatasetConfig(submodel=2, size=300, chunk_size=100, seed=3)
    config = DatasetConfig(**{**plain.to_dict(), "around": digest(anchors),
                              "spread": (0.01, 0.05)})
    assert "around" not in plain.to_dict() and config.key != plain.key
    out = str(tmp_path / "around")
    generate_dataset(config, out, anchors=anchors, **QUIET)
    data = load_dataset(out)
    assert np.bincount(data.bucket, minlength=3).tolist() == [150, 105, 45]

    def nearest(x):  # L-inf distance of each record to its nearest anchor
        return np.abs(x[:, None, :] - anchors[None]).max(axis=2).min(axis=1)

    # the free bucket holds base proposals only: an anchor plus noise of scale <= 0.05
    assert np.median(nearest(data.features[data.bucket == 2])) < 0.2
    uniform = np.random.default_rng(0).random((100, 16))
    assert np.median(nearest(uniform)) > 0.4
    # resuming needs no anchors: the folder keeps them
    os.remove(chunk_path(out, 1))
    generate_dataset(config, out, **QUIET)
    _same(data, load_dataset(out))
    with pytest.raises(ValueError, match="needs them"):
        generate_dataset(config, str(tmp_path / "none"), **QUIET)
    with pytest.raises(ValueError, match="not the configuration's"):
        generate_dataset(config, str(tmp_path / "other"), anchors=anchors[:-1], **QUIET)


def test_bad_anchors_are_refused_with_what_is_wrong(robot, pickup_anchors, tmp_path):
    from sca_gym.dataset.anchors import anchor_features, digest, load_anchors, save_anchors

    q, anchors = pickup_anchors
    with pytest.raises(ValueError, match=r"shape \(N, 29\)"):
        anchor_features(robot, submodel(2), q[:, :14])
    bad = q.copy()
    bad[4, 20] = np.nan
    with pytest.raises(ValueError, match="anchor 4 holds NaN"):
        anchor_features(robot, submodel(2), bad)
    bad = q.copy()
    j = submodel(2).features[0]
    bad[7, j] = robot.upper[j] + 0.1
    with pytest.raises(ValueError, match=f"anchor 7: joint {robot.joint_names[j]}"):
        anchor_features(robot, submodel(2), bad)
    save_anchors(str(tmp_path), anchors[:-1])
    with pytest.raises(ValueError, match="other anchors"):
        load_anchors(str(tmp_path), digest(anchors), 16)
    with open(tmp_path / "anchors.npz", "r+b") as fh:
        fh.seek(60)
        fh.write(b"\xff" * 16)
    with pytest.raises(ValueError, match="not a readable anchors file"):
        load_anchors(str(tmp_path), digest(anchors), 16)


def test_datasets_of_one_submodel_load_as_one(tmp_path, reference):
    from sca_gym.dataset import load_datasets

    out = str(tmp_path / "seed4")
    generate_dataset(DatasetConfig(**{**SMALL.to_dict(), "seed": 4}), out, **QUIET)
    first = str(tmp_path / "seed3")
    generate_dataset(SMALL, first, **QUIET)
    both = load_datasets([first, out])
    assert len(both) == 600 and [p["records"] for p in both.manifest["parts"]] == [300, 300]
    np.testing.assert_array_equal(both.features[:300], reference.features)
    assert both.manifest["counts"]["collided"] == 300
    other = str(tmp_path / "sm4")
    generate_dataset(DatasetConfig(submodel=4, size=100, chunk_size=100), other, **QUIET)
    with pytest.raises(ValueError, match="submodel: 4 != 1"):
        load_datasets([first, other])
