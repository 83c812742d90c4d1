"""Whole-body Gamma (paper eq. 4-5) through the fused evaluators."""

import numpy as np
import pytest

from sca_gym import SUBMODELS, Boundary, submodel
from sca_gym.boundary.compiled import live_widths
from sca_gym.learning import Network
from sca_gym.postures import posture


def _network(dim: int, rng: np.random.Generator) -> Network:
    widths = (dim, 50, 30, 10, 2)
    pairs = list(zip(widths, widths[1:], strict=False))
    return Network([rng.normal(size=(o, i)) * 1.5 / np.sqrt(i) for i, o in pairs],
                   [rng.normal(size=o) * 0.5 for o in widths[1:]])


@pytest.fixture(scope="module")
def networks():
    rng = np.random.default_rng(0)
    return {sm.number: _network(sm.dim, rng) for sm in SUBMODELS}


@pytest.fixture(scope="module")
def boundary(networks, robot):
    return Boundary(networks, robot, dtype=np.float64)


def _features(robot, k, q):
    sm = submodel(k)
    return (q[..., sm.features] - robot.lower[sm.features]) / (
        robot.upper - robot.lower)[sm.features]


def test_gamma_is_each_submodels_network_on_its_features(boundary, networks, robot):
    q = robot.sample(20, 1)
    g = boundary.gamma(q)
    assert g.shape == (20, 10)
    for k in range(1, 11):
        np.testing.assert_allclose(g[:, k - 1], networks[k].gamma(_features(robot, k, q)),
                                   rtol=1e-12, atol=1e-12)


def test_gradient_is_central_finite_differences(boundary, robot):
    q = robot.sample(5, 2)
    _, grad = boundary.gamma_and_grad(q)
    eps = 1e-6
    numeric = np.stack([(boundary.gamma(q + eps * e) - boundary.gamma(q - eps * e)) / (2 * eps)
                        for e in np.eye(29)], axis=-1)
    scale = np.abs(numeric).max(axis=-1, keepdims=True)
    assert (np.abs(grad - numeric) / scale).max() < 1e-5
    for sm in SUBMODELS:  # joints a submodel does not use: exact zeros
        unused = np.setdiff1d(np.arange(29), sm.features)
        assert (grad[:, sm.number - 1, unused] == 0).all()


def test_single_and_batch_agree(boundary, robot):
    q = robot.sample(8, 3)
    g, d = boundary.gamma_and_grad(q)
    for i in range(8):
        gi, di = boundary.gamma_and_grad(q[i])
        assert gi.shape == (10,) and di.shape == (10, 29)
        np.testing.assert_allclose(gi, g[i], rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(di, d[i], rtol=1e-13, atol=1e-13)


def test_batches_over_several_blocks_match_one_posture_at_a_time(boundary, networks, robot):
    from sca_gym.boundary.kernels import BATCH_CHUNK

    n = 2 * BATCH_CHUNK + 37  # two full blocks (on two threads) and a short one
    q = robot.sample(n, 9)
    g, d = boundary.gamma_and_grad(q)
    assert np.array_equal(boundary.gamma(q), g)
    torch_b = Boundary(networks, robot, backend="torch", dtype=np.float64)  # its own blocks
    gt, dt = torch_b.gamma_and_grad(q)
    np.testing.assert_allclose(gt, g, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(dt, d, rtol=1e-12, atol=1e-11)
    for i in (0, BATCH_CHUNK - 1, BATCH_CHUNK, n - 1):
        gi, di = boundary.gamma_and_grad(q[i])
        np.testing.assert_allclose(g[i], gi, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(d[i], di, rtol=1e-13, atol=1e-13)


def test_numba_and_torch_agree_with_numpy(networks, boundary, robot):
    q = robot.sample(64, 4)
    ref_g, ref_d = boundary.gamma_and_grad(q)
    numba = Boundary(networks, robot, backend="numba", dtype=np.float64)
    for i in range(3):
        g, d = numba.gamma_and_grad(q[i])
        np.testing.assert_allclose(g, ref_g[i], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(d, ref_d[i], rtol=1e-12, atol=1e-12)
    numba32 = Boundary(networks, robot, backend="numba", dtype=np.float32)
    for i in range(3):  # the float32 kernel stays in float32 (padding and tanh included)
        g, d = numba32.gamma_and_grad(q[i].astype(np.float32))
        assert g.dtype == d.dtype == np.float32
        g64, _ = numba32.gamma_and_grad(q[i])  # float64 input: cast to the kernel's dtype
        np.testing.assert_array_equal(g64, g)
        np.testing.assert_allclose(g, ref_g[i], rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(d, ref_d[i], rtol=1e-4, atol=1e-3)
    bad = q[0].copy()
    bad[7] = np.nan
    with pytest.raises(ValueError, match="NaN"):  # the kernel's own finiteness check
        numba.gamma_and_grad(bad)
    for dtype, tol in ((np.float64, 1e-12), (np.float32, 1e-5)):
        torch_b = Boundary(networks, robot, backend="torch", dtype=dtype)
        g, d = torch_b.gamma_and_grad(q)
        assert g.dtype == dtype
        np.testing.assert_allclose(g, ref_g, rtol=tol, atol=tol)
        np.testing.assert_allclose(d, ref_d, rtol=tol, atol=tol * 10)
        numpy32 = Boundary(networks, robot, dtype=dtype).gamma(q)
        np.testing.assert_allclose(numpy32, g, rtol=tol, atol=tol)
    import torch

    tq = torch.as_tensor(q)
    g, _ = Boundary(networks, robot, backend="torch", dtype=np.float64).gamma_and_grad(tq)
    assert isinstance(g, torch.Tensor)


def test_native_kernel_matches_the_numba_kernel(networks, robot):
    from sca_gym.boundary.compiled import kernels

    k = kernels()
    if "single_native" not in k:
        pytest.skip("the native kernel was not built (no C compiler at install)")
    q = robot.sample(16, 5)
    q[3] = robot.lower - 0.3  # outside the limits: the networks extrapolate
    for dtype, tol in ((np.float64, 1e-13), (np.float32, 1e-5)):
        params, ints = Boundary(networks, robot, backend="numba", dtype=dtype).packed
        for x in q.astype(dtype):
            g, d, ok = k["single_native"](x, params, ints, True)
            g_ref, d_ref, _ = k["single_numba"](x, params, ints, True)
            assert ok and g.dtype == d.dtype == dtype
            np.testing.assert_allclose(g, g_ref, rtol=tol, atol=tol)
            np.testing.assert_allclose(d, d_ref, rtol=tol, atol=tol * 10)
            g_only, d_none, _ = k["single_native"](x, params, ints, False)
            assert d_none.shape == (0, 29)
            np.testing.assert_array_equal(g_only, g)
        strided = np.stack([q[0], q[1]], axis=1).astype(dtype)[:, 0]  # not contiguous
        np.testing.assert_allclose(k["single_native"](strided, params, ints, True)[0],
                                   k["single_numba"](q[0].astype(dtype), params, ints,
                                                     True)[0], rtol=tol, atol=tol)
        bad = q[0].astype(dtype)
        bad[28] = np.inf
        assert not k["single_native"](bad, params, ints, True)[2]
        # the Python entry point: the same kernel, its own checks
        from sca_gym.boundary.native import entry

        gamma = entry()
        x = q[2].astype(dtype)
        g, d = gamma(x, params, ints, True)
        g_ref, d_ref, _ = k["single_native"](x, params, ints, True)
        np.testing.assert_array_equal(g, g_ref)
        np.testing.assert_array_equal(d, d_ref)
        assert gamma(x, params, ints, False)[1] is None
        with pytest.raises(ValueError, match="NaN"):
            gamma(bad, params, ints, True)
        # q is converted to the kernel's dtype; the weights are not
        np.testing.assert_allclose(gamma(x.astype(np.float16), params, ints, True)[0],
                                   gamma(x.astype(np.float16).astype(dtype), params, ints,
                                         True)[0])
        with pytest.raises(TypeError, match="float32 or float64"):
            gamma(x, params.astype(np.float16), ints, True)
        with pytest.raises(TypeError, match="packing"):  # an error, not a read past them
            gamma(x, params[:-1].copy(), ints, True)
        with pytest.raises(ValueError, match="shape"):
            gamma(x[:20].copy(), params, ints, True)


def test_native_batch_kernel_matches_numpy(networks, robot):
    """Backend "numba", float32, Gamma alone: the native batch kernel (postures in the
    vector lanes, partial tiles, several blocks over the threads) gives numpy's Gamma;
    float64 batches and gradients stay numpy's."""
    from sca_gym.boundary import native
    from sca_gym.boundary.kernels import NATIVE_CHUNK

    if native.entry() is None:
        pytest.skip("the native kernel was not built (no C compiler at install)")
    b32 = Boundary(networks, robot, backend="numba", dtype=np.float32)
    ref32 = Boundary(networks, robot, dtype=np.float32)
    q = robot.sample(2 * NATIVE_CHUNK + 21, 4)
    q[5] = robot.lower - 0.2  # outside the limits
    for n in (1, 15, 17, len(q)):
        g = b32.gamma(q[:n])
        assert g.shape == (n, 10) and g.dtype == np.float32
        np.testing.assert_allclose(g, ref32.gamma(q[:n]), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(b32.gamma(q[::2]), ref32.gamma(q[::2]), rtol=1e-4,
                               atol=1e-4)  # not contiguous
    g, d = b32.gamma_and_grad(q[:40])  # gradients: numpy's batch
    np.testing.assert_array_equal(g, ref32.gamma_and_grad(q[:40])[0])
    b64 = Boundary(networks, robot, backend="numba", dtype=np.float64)
    np.testing.assert_array_equal(b64.gamma(q[:40]),
                                  Boundary(networks, robot, dtype=np.float64).gamma(q[:40]))
    from sca_gym.boundary import _native

    params, ints = b32.packed
    with pytest.raises(TypeError, match="float32"):
        _native.gamma_batch(q[:4], params, ints, np.empty((4, 10), np.float32))
    with pytest.raises(ValueError, match="out"):
        _native.gamma_batch(q[:4].astype(np.float32), params, ints,
                            np.empty((3, 10), np.float32))
    with pytest.raises(TypeError, match="packing"):
        _native.gamma_batch(q[:4].astype(np.float32), params[:-1].copy(), ints,
                            np.empty((4, 10), np.float32))


def test_native_rows_are_the_collision_rows(networks, robot):
    """_native.Rows (the IK's learned rows, on a worker thread or in line) gives
    collision_rows of the kernel's Gamma and gradient, for the posture asked even when
    another one was started, and refuses bad input."""
    import math

    from sca_gym.boundary import native
    from sca_gym.constraints import collision_rows

    columns = np.concatenate([np.full(6, -1), np.arange(29)])
    q = robot.sample(12, 9)
    for dtype in (np.float32, np.float64):
        b = Boundary(networks, robot, backend="numba", dtype=dtype)
        for threaded in (True, False):
            rows = native.rows(*b.packed, columns, 0.2, math.exp(-1.0), threaded)
            if rows is None:
                pytest.skip("the native kernel was not built (no C compiler at install)")
            for i, x in enumerate(q):
                rows.start(q[i - 1] if i % 3 == 0 else x)  # every third: another posture
                C, d = rows.rows(x)
                g_ref, grad = b.gamma_and_grad(x)
                C_ref, d_ref = collision_rows(g_ref, grad, -1.0, 0.2, columns)
                assert C.shape == (10, 35) and C.dtype == d.dtype == np.float64
                np.testing.assert_array_equal(C, C_ref)
                np.testing.assert_array_equal(d, d_ref)
            bad = q[0].copy()
            bad[3] = np.nan
            with pytest.raises(ValueError, match="NaN"):
                rows.start(bad)
                rows.rows(bad)
            with pytest.raises(ValueError, match="shape"):
                rows.rows(q[0][:28])
            # a strided float64 view, a float32 copy and a list: the same rows
            for same in (np.stack([q[1], q[2]], axis=1)[:, 0], q[1].astype(np.float32),
                         q[1].tolist()):
                rows.start(same)
                ref = rows.rows(np.array(same, dtype=np.float64))[0]
                rows.start(same)
                np.testing.assert_array_equal(rows.rows(same)[0], ref)
        # two threaded objects share the worker: jobs posted in turn, each its own rows
        first, second = (native.rows(*b.packed, columns, m, math.exp(-1.0), True)
                         for m in (0.0, 0.5))
        for x, y in zip(q[:6], q[6:], strict=True):
            first.start(x)
            second.start(y)
            for rows, z, m in ((second, y, 0.5), (first, x, 0.0)):
                g_ref, grad = b.gamma_and_grad(z)
                C_ref, d_ref = collision_rows(g_ref, grad, -1.0, m, columns)
                C, d = rows.rows(z)
                np.testing.assert_array_equal(C, C_ref)
                np.testing.assert_array_equal(d, d_ref)
        first.start(q[0])
        del first  # a job still posted: the object leaves the worker cleanly
        with pytest.raises(ValueError, match="columns"):
            native.rows(*b.packed, np.array([0, 29]), 0.0, 0.5, False)
        with pytest.raises(TypeError, match="packing"):
            native.rows(b.packed[0][:-1].copy(), b.packed[1], columns, 0.0, 0.5, False)


def test_without_the_native_kernel_the_numba_loops_serve(robot):
    """SCA_GYM_NATIVE=0 (or a machine without a C compiler at install): backend "numba"
    falls back to the numba loops, with the same results."""
    import json
    import os
    import subprocess
    import sys

    code = ("import json, numpy as np; from sca_gym import Boundary, ICub;"
            "from sca_gym.boundary.compiled import kernels; r = ICub();"
            "b = Boundary.load(robot=r, backend='numba', dtype=np.float32);"
            "g, d = b.gamma_and_grad(r.sample(1, 0)[0].astype(np.float32));"
            "print(json.dumps([sorted(kernels()), g.tolist()]))")
    env = {**os.environ, "SCA_GYM_NATIVE": "0"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout
    names, g = json.loads(out.strip().splitlines()[-1])
    assert names == ["single", "single_numba"]
    q = robot.sample(1, 0)[0].astype(np.float32)
    ref, _ = Boundary.load(robot=robot, backend="numba", dtype=np.float32).gamma_and_grad(q)
    np.testing.assert_allclose(g, ref, rtol=1e-5, atol=1e-5)


def test_mirrored_submodels_use_the_partners_network(networks, robot):
    learned = {k: n for k, n in networks.items() if submodel(k).learned}
    assert sorted(learned) == [1, 2, 3, 4, 8, 9]
    mirrored = Boundary(learned, robot, dtype=np.float64)
    assert mirrored.sources == {1: 1, 2: 2, 3: 3, 4: 4, 5: 3, 6: 2, 7: 4, 8: 8, 9: 9, 10: 9}
    q = robot.sample(30, 5)
    g, d = mirrored.gamma_and_grad(q)
    for k, partner in ((5, 3), (6, 2), (7, 4), (10, 9)):
        # Gamma_k(q) = Gamma_partner(mirror(q)): the mirror image of the posture
        np.testing.assert_allclose(g[:, k - 1], mirrored.gamma(robot.mirror(q))[:, partner - 1],
                                   rtol=1e-12, atol=1e-12)
        perm, flip = submodel(k).mirror_map
        x = _features(robot, k, q)[:, perm]
        x = np.where(flip, 1 - x, x)
        np.testing.assert_allclose(g[:, k - 1], networks[partner].gamma(x), rtol=1e-12)
    eps = 1e-6
    e = np.eye(29)[robot.index("torso_yaw")]
    numeric = (mirrored.gamma(q + eps * e) - mirrored.gamma(q - eps * e)) / (2 * eps)
    np.testing.assert_allclose(d[..., robot.index("torso_yaw")], numeric, rtol=1e-5,
                               atol=1e-7)


def test_queries_and_bad_input(boundary, robot):
    q = robot.sample(10, 6)
    g = boundary.gamma(q)
    np.testing.assert_array_equal(boundary.min_gamma(q), g.min(1))
    np.testing.assert_array_equal(boundary.is_free(q), (g > 0).all(1))
    np.testing.assert_array_equal(boundary.is_free(q, margin=0.5), (g > 0.5).all(1))
    assert isinstance(boundary.is_free(q[0]), bool)
    assert isinstance(boundary.min_gamma(q[0]), float)
    outside = q[0].copy()
    outside[0] = robot.upper[0] + 0.3
    _, flag = boundary.gamma(np.stack([q[1], outside]), flag=True)
    assert flag.tolist() == [False, True]
    for bad, msg in ((np.zeros(28), "shape"), (np.zeros((3, 30)), "shape"),
                     (np.full(29, np.nan), "NaN"), (np.full((2, 29), np.inf), "NaN")):
        with pytest.raises(ValueError, match=msg):
            boundary.gamma(bad)
    with pytest.raises(ValueError, match="no network for submodel 2"):
        Boundary({1: _network(14, np.random.default_rng(0))}, robot)
    with pytest.raises(ValueError, match="unknown backend"):
        Boundary({}, robot, backend="jax")


def test_gamma_rows_are_eq6_on_every_kernel_and_gamma_of_picks_submodels(robot):
    # One door for the rows: whichever kernel serves (native C, numpy), C = -dGamma/dq
    # on the chosen columns (zero on -1) and d = ln(max(Gamma - m + 1, e^floor)).
    from sca_gym.constraints import collision_rows

    q = posture("home", robot)
    columns = np.array([-1, -1, 15, 16, 17, 18])
    for backend in ("native", "numpy"):
        boundary = Boundary.load(robot=robot, backend=backend)
        rows = boundary.rows(columns, margin=0.5)
        C, d = rows(q)
        gamma, grad = boundary.gamma_and_grad(q)
        C_ref, d_ref = collision_rows(gamma, grad, margin=0.5, columns=columns)
        np.testing.assert_allclose(C, C_ref, atol=1e-9)
        np.testing.assert_allclose(d, d_ref, atol=1e-9)
        assert rows.min_gamma == pytest.approx(gamma.min())
        np.testing.assert_array_equal(boundary.gamma_of(q, [4, 1]), gamma[[3, 0]])
        g, dg = boundary.gamma_of(q, (7,), grad=True)
        np.testing.assert_array_equal(dg, grad[[6]])
        bad = q.copy()
        bad[3] = np.nan
        with pytest.raises(ValueError, match="NaN or inf"):
            rows(bad)
    with pytest.raises(ValueError, match="numbers 1 to 10"):
        boundary.gamma_of(q, [0])
    with pytest.raises(ValueError, match="joint indices"):
        boundary.rows([29])


def test_networks_of_other_widths_fuse_with_zero_padding_exactly(robot):
    # Networks of several widths (here 96-48-24 for the arm submodels, 50-30-10 for the
    # others) fuse at the widest: the narrower ones get zero units, which changes neither
    # Gamma nor its gradient: each submodel's column is its own network's, eq. (5) too.
    # The native kernel stops each layer at the submodel's own width (its live widths).
    rng = np.random.default_rng(11)
    nets = {}
    for sm in SUBMODELS:
        if sm.learned:
            hidden = (96, 48, 24) if sm.number in (1, 2, 3) else (50, 30, 10)
            widths = (sm.dim, *hidden, 2)
            nets[sm.number] = Network(
                [rng.normal(size=(o, i)) / np.sqrt(i) for i, o in zip(widths, widths[1:],
                                                                      strict=False)],
                [rng.normal(size=o) * 0.3 for o in widths[1:]])
    q = np.array([posture(p, robot) for p in ("home", "zero", "hands_crossed")])
    for backend in ("numpy", "native"):
        boundary = Boundary(nets, robot, backend=backend, dtype=np.float64)
        assert boundary.weights.w2.shape[1:] == (48, 96)
        live = {tuple(w) for w in live_widths(boundary.weights)}
        assert live == {(96, 48, 24), (56, 32, 16)}
        g, dg = boundary.gamma_and_grad(q)
        for sm in SUBMODELS:
            if not sm.learned:
                continue  # mirrored: see test_mirrored_submodels_use_the_partners_network
            span = (robot.upper - robot.lower)[sm.features]
            x = (q[:, sm.features] - robot.lower[sm.features]) / span
            g_own, dx = nets[sm.number].gamma_and_grad(x)
            np.testing.assert_allclose(g[:, sm.number - 1], g_own, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(dg[:, sm.number - 1][:, sm.features], dx / span,
                                       rtol=1e-9, atol=1e-9)
