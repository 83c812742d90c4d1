"""Pinocchio kinematics of the iCub over the 29 controlled joints.

Two flavours share this class:

* fixed base: configuration ``q`` (29,) in radians, the root link at the world origin;
  velocities ``dq`` (29,).
* floating base: configuration ``q`` (36,) = base position (3, m), base orientation as a
  unit quaternion (x, y, z, w), then the 29 joints; velocity (35,) = base linear and
  angular velocity in the base frame (Pinocchio's free-flyer convention), then the
  29 joint velocities.

The neck joints are held at 0 rad and never appear in ``q`` or in Jacobian columns.
Jacobians are expressed in ``LOCAL_WORLD_ALIGNED``: rows 0-2 are the linear velocity of
the frame origin in world axes, rows 3-5 the angular velocity in world axes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from .checks import as_batch, check_limits

BASE_CONFIG = 7  # position + quaternion
BASE_VELOCITY = 6


class Kinematics:
    """Forward kinematics, frame Jacobians and centre of mass of the iCub."""

    def __init__(self, urdf_path: str, joint_names: Sequence[str], lower: np.ndarray,
                 upper: np.ndarray, floating_base: bool = False) -> None:
        if floating_base:
            self.model = pin.buildModelFromUrdf(urdf_path, pin.JointModelFreeFlyer())
        else:
            self.model = pin.buildModelFromUrdf(urdf_path)
        self.data = self.model.createData()
        self.floating_base = floating_base
        self.joint_names = tuple(joint_names)
        self._lower, self._upper = lower, upper
        ids = [self.model.getJointId(name) for name in self.joint_names]
        self._iq = np.array([self.model.joints[i].idx_q for i in ids])
        self._iv = np.array([self.model.joints[i].idx_v for i in ids])
        if floating_base:
            self._iq = np.concatenate([np.arange(BASE_CONFIG), self._iq])
            self._iv = np.concatenate([np.arange(BASE_VELOCITY), self._iv])
        self.nq = len(self._iq)
        self.nv = len(self._iv)
        self._q_full = pin.neutral(self.model)  # neck joints stay at 0
        self._frame_ids: dict[str, int] = {}

    # -- configuration -------------------------------------------------------------
    def neutral(self) -> np.ndarray:
        """Joints at 0 rad, or at the nearest limit where 0 is outside the range (elbows);
        floating, the base at the origin with identity orientation."""
        joints = np.clip(np.zeros(len(self.joint_names)), self._lower, self._upper)
        if self.floating_base:
            return np.concatenate([[0, 0, 0, 0, 0, 0, 1.0], joints])
        return joints

    def check(self, q: object, clip: bool = False) -> np.ndarray:
        """Validated copy of one configuration, shape (nq,).

        Raises:
            ValueError: wrong shape, NaN/inf, a zero quaternion, or a joint outside its
                limits (unless ``clip``).
        """
        arr, single = as_batch(q, self.nq)
        if not single:
            raise ValueError(f"q must be one configuration of shape ({self.nq},), "
                             f"got {arr.shape}; loop over rows for a batch")
        arr = arr[0].copy()
        joints = arr[BASE_CONFIG:] if self.floating_base else arr
        if clip:
            np.clip(joints, self._lower, self._upper, out=joints)
        else:
            check_limits(joints[None], self._lower, self._upper, self.joint_names)
        if self.floating_base:
            norm = np.linalg.norm(arr[3:7])
            if norm < 1e-9:
                raise ValueError("q[3:7] is the base quaternion (x, y, z, w) and must "
                                 "not be zero")
            arr[3:7] /= norm
        return arr

    def _full(self, q: np.ndarray) -> np.ndarray:
        self._q_full[self._iq] = q
        return self._q_full

    def integrate(self, q: object, v: object) -> np.ndarray:
        """Configuration reached from ``q`` moving with velocity ``v`` for one unit of
        time (on the quaternion manifold for the floating base)."""
        q = self.check(q, clip=True)
        v_arr, _ = as_batch(v, self.nv, "v")
        v_full = np.zeros(self.model.nv)
        v_full[self._iv] = v_arr[0]
        return pin.integrate(self.model, self._full(q), v_full)[self._iq]

    # -- frames ----------------------------------------------------------------------
    def frame_id(self, frame: str) -> int:
        """Pinocchio id of a URDF link or frame; ValueError listing close names."""
        if frame not in self._frame_ids:
            if not self.model.existFrame(frame):
                close = [f.name for f in self.model.frames if frame.split("_")[-1] in f.name]
                raise ValueError(f"unknown frame '{frame}'; similar frames: {close[:10]}")
            self._frame_ids[frame] = self.model.getFrameId(frame)
        return self._frame_ids[frame]

    def link_poses(self, q: object, links: Sequence[str], clip: bool = False) -> np.ndarray:
        """World poses of ``links`` as homogeneous matrices, shape (len(links), 4, 4)."""
        q = self.check(q, clip)
        ids = [self.frame_id(name) for name in links]
        pin.forwardKinematics(self.model, self.data, self._full(q))
        out = np.empty((len(ids), 4, 4))
        for k, fid in enumerate(ids):
            out[k] = pin.updateFramePlacement(self.model, self.data, fid).homogeneous
        return out

    def frame_pose(self, q: object, frame: str, clip: bool = False) -> np.ndarray:
        """World pose of one frame, (4, 4): rotation ``[:3, :3]``, position ``[:3, 3]`` (m)."""
        return self.link_poses(q, [frame], clip)[0]

    def frame_jacobian(self, q: object, frame: str, clip: bool = False) -> np.ndarray:
        """Jacobian of ``frame`` in LOCAL_WORLD_ALIGNED, shape (6, nv)."""
        q = self.check(q, clip)
        jac = pin.computeFrameJacobian(self.model, self.data, self._full(q),
                                       self.frame_id(frame), pin.LOCAL_WORLD_ALIGNED)
        return jac[:, self._iv]

    def com(self, q: object, clip: bool = False) -> np.ndarray:
        """Centre of mass in world coordinates, (3,) m."""
        q = self.check(q, clip)
        return pin.centerOfMass(self.model, self.data, self._full(q)).copy()

    def com_jacobian(self, q: object, clip: bool = False) -> np.ndarray:
        """Jacobian of the centre of mass, (3, nv)."""
        q = self.check(q, clip)
        return pin.jacobianCenterOfMass(self.model, self.data, self._full(q))[:, self._iv]
