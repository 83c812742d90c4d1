"""ICub: joints, limits, normalisation, input checks and kinematics vs PyBullet."""

import os

import numpy as np
import pybullet
import pytest

from sca_gym import JOINT_NAMES, ICub


def test_29_joints_without_neck(robot):
    assert robot.joint_names == JOINT_NAMES
    assert len(robot.joint_names) == 29
    assert not any(n.startswith("neck") for n in robot.joint_names)
    assert robot.joint_names[:3] == ("torso_pitch", "torso_roll", "torso_yaw")
    assert np.all(robot.lower < robot.upper)


def test_limits_come_from_the_urdf(robot):
    i = robot.index("l_elbow")
    assert robot.lower[i] == pytest.approx(np.deg2rad(15.0), abs=1e-6)
    assert robot.upper[i] == pytest.approx(1.8500490071139892)


def test_unknown_model_lists_available():
    with pytest.raises(ValueError, match="iCubGazeboV2_5"):
        ICub("iCubMoon")


def test_normalize_round_trip_single_and_batch(robot):
    q = robot.sample(7, 0)
    x = robot.normalize(q)
    assert x.shape == (7, 29) and x.min() >= 0 and x.max() <= 1
    np.testing.assert_allclose(robot.denormalize(x), q, atol=1e-12)
    np.testing.assert_allclose(robot.normalize(robot.lower), 0.0)
    np.testing.assert_allclose(robot.normalize(robot.upper), 1.0)
    assert robot.denormalize(x[0]).shape == (29,)


@pytest.mark.parametrize("bad, message", [
    (np.zeros(28), "shape"),
    (np.zeros((2, 3, 29)), "shape"),
    ([float("nan")] + [0.0] * 28, "NaN"),
    ([float("inf")] + [0.0] * 28, "inf"),
    ("abc", "numeric"),
])
def test_bad_postures_raise(robot, bad, message):
    with pytest.raises(ValueError, match=message):
        robot.check_posture(bad)


def test_out_of_limits_names_the_joint_unless_clipped(robot):
    q = robot.zero()
    q[robot.index("r_knee")] = 1.0
    with pytest.raises(ValueError, match="r_knee"):
        robot.check_posture(q)
    with pytest.raises(ValueError, match="r_knee"):
        robot.fixed.frame_pose(q, "r_sole")
    clipped = robot.check_posture(q, clip=True)
    assert clipped[robot.index("r_knee")] == robot.upper[robot.index("r_knee")]
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        robot.denormalize(np.full(29, 1.5))


def test_mirror_is_an_involution_with_symmetric_limits(robot):
    q = robot.sample(5, 1)
    np.testing.assert_array_equal(robot.mirror(robot.mirror(q)), q)
    m = robot.mirror(q)
    assert m[0, robot.index("l_elbow")] == q[0, robot.index("r_elbow")]
    assert m[0, robot.index("torso_yaw")] == -q[0, robot.index("torso_yaw")]
    # the mirror of any posture within the limits is within the limits
    robot.check_posture(robot.mirror(robot.lower))
    robot.check_posture(robot.mirror(robot.upper))


def test_a_resolved_urdf_left_by_another_install_is_written_again(robot, tmp_path,
                                                                  monkeypatch):
    # The copy is per model; an environment since removed left one naming its meshes.
    import re
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    path = robot.resolved_urdf()
    stale = open(path).read().replace(robot.package_dir, str(tmp_path / "gone"))
    open(path, "w").write(stale)
    assert robot.resolved_urdf() == path
    meshes = re.findall(r'<mesh filename="([^"]+)"', open(path).read())
    assert meshes and all(os.path.exists(m) for m in meshes)
    body = pybullet.connect(pybullet.DIRECT)
    try:
        pybullet.loadURDF(path, useFixedBase=True, flags=pybullet.URDF_MERGE_FIXED_LINKS,
                          physicsClientId=body)
    finally:
        pybullet.disconnect(body)


@pytest.fixture(scope="module")
def bullet(robot):
    client = pybullet.connect(pybullet.DIRECT)
    # PyBullet cannot query a body with the iCub's 212 links: merge the fixed ones.
    body = pybullet.loadURDF(robot.resolved_urdf(), useFixedBase=True,
                             flags=pybullet.URDF_MERGE_FIXED_LINKS, physicsClientId=client)
    joints, links = {}, {}
    for i in range(pybullet.getNumJoints(body, physicsClientId=client)):
        info = pybullet.getJointInfo(body, i, physicsClientId=client)
        joints[info[1].decode()] = i
        links[info[12].decode()] = i
    yield client, body, joints, links
    pybullet.disconnect(client)


def test_link_poses_match_pybullet(robot, bullet):
    client, body, joints, links = bullet
    names = sorted(links)
    assert len(names) == 32  # the moving links
    rng = np.random.default_rng(0)
    worst_pos = worst_rot = 0.0
    for q in robot.sample(100, rng):
        for name, value in zip(robot.joint_names, q, strict=True):
            pybullet.resetJointState(body, joints[name], value, physicsClientId=client)
        ours = robot.fixed.link_poses(q, names)
        for k, name in enumerate(names):
            state = pybullet.getLinkState(body, links[name], computeForwardKinematics=True,
                                          physicsClientId=client)
            rot = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            worst_pos = max(worst_pos, np.abs(np.array(state[4]) - ours[k, :3, 3]).max())
            worst_rot = max(worst_rot, np.abs(rot - ours[k, :3, :3]).max())
    # PyBullet stores poses in float32-rounded fields at these magnitudes
    assert worst_pos < 1e-6
    assert worst_rot < 1e-5


def test_jacobians_match_finite_differences(robot):
    q = robot.sample(1, 3)[0]
    kin = robot.fixed
    jac = kin.frame_jacobian(q, "l_hand")
    eps = 1e-6
    for i in (0, 5, 15, 18):
        dq = np.zeros(29)
        dq[i] = eps
        num = (kin.frame_pose(q + dq, "l_hand")[:3, 3] - kin.frame_pose(q - dq, "l_hand")[:3, 3])
        np.testing.assert_allclose(jac[:3, i], num / (2 * eps), atol=1e-7)
        num_com = (kin.com(q + dq) - kin.com(q - dq)) / (2 * eps)
        np.testing.assert_allclose(kin.com_jacobian(q)[:, i], num_com, atol=1e-7)


def test_floating_base_with_identity_base_equals_fixed(robot):
    q = robot.sample(1, 4)[0]
    qf = np.concatenate([[0, 0, 0, 0, 0, 0, 1.0], q])
    np.testing.assert_allclose(robot.floating.frame_pose(qf, "r_hand"),
                               robot.fixed.frame_pose(q, "r_hand"), atol=1e-12)
    jac = robot.floating.frame_jacobian(qf, "r_sole")
    assert jac.shape == (6, 35)
    np.testing.assert_allclose(jac[:, 6:], robot.fixed.frame_jacobian(q, "r_sole"),
                               atol=1e-12)
    assert robot.floating.com_jacobian(qf).shape == (3, 35)
    # moving the base moves every frame rigidly
    shifted = qf.copy()
    shifted[:3] = [0.1, -0.2, 0.5]
    np.testing.assert_allclose(robot.floating.frame_pose(shifted, "r_hand")[:3, 3],
                               robot.fixed.frame_pose(q, "r_hand")[:3, 3] + [0.1, -0.2, 0.5])
    with pytest.raises(ValueError, match="quaternion"):
        robot.floating.com(np.concatenate([np.zeros(7), q]))
    with pytest.raises(ValueError, match="unknown frame"):
        robot.fixed.frame_pose(q, "l_tentacle")
