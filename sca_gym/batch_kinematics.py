"""Forward kinematics of many postures at once, in numpy (fixed base).

Pinocchio places one posture at a time (~140 us for the 39 collision links from
Python). Screening thousands of proposals needs only the link frames, for a batch:
each link's pose is its parent's pose times the joint's ``<origin>`` times the joint
rotation ``R(axis, q) = I + sin(q) K + (1 - cos(q)) K^2`` (Rodrigues, ``K`` the
cross-product matrix of the unit axis). Joints outside the 29 controlled ones (neck,
fixed joints) sit at 0. Agrees with :meth:`Kinematics.link_poses` to rounding.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np

from .robot import ICub, _origin_matrix


def skew(axis: np.ndarray) -> np.ndarray:
    """The cross-product matrix K of ``axis`` (3,): ``K v = axis x v``."""
    x, y, z = axis
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def joint_rotations(k: np.ndarray, k2: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(N, 4, 4) homogeneous rotations ``I + sin(theta) K + (1 - cos(theta)) K^2`` about
    the unit axis of ``K`` (``k2 = K @ K``), angles theta (N,)."""
    rot = np.tile(np.eye(4), (len(theta), 1, 1))
    rot[:, :3, :3] += (np.sin(theta)[:, None, None] * k
                       + (1.0 - np.cos(theta))[:, None, None] * k2)
    return rot


class BatchForwardKinematics:
    """World poses of ``links`` for batches of postures ``q`` (N, 29)."""

    def __init__(self, robot: ICub, links: Sequence[str]) -> None:
        root = ET.parse(robot.urdf_path).getroot()
        parent_joint = {}
        for j in root.findall("joint"):
            axis = j.find("axis")
            axis = (np.array([float(v) for v in axis.get("xyz").split()])
                    if axis is not None else np.array([1.0, 0.0, 0.0]))
            index = robot.joint_names.index(j.get("name")) if (
                j.get("type") in ("revolute", "continuous")
                and j.get("name") in robot.joint_names) else -1
            parent_joint[j.find("child").get("link")] = (
                j.find("parent").get("link"), _origin_matrix(j.find("origin")),
                axis / max(np.linalg.norm(axis), 1e-300), index)
        self.links = tuple(links)
        # Topological order of every link on the way to the requested ones.
        order: list[str] = []

        def visit(link: str) -> None:
            if link in order:
                return
            if link in parent_joint:
                visit(parent_joint[link][0])
            order.append(link)

        for link in self.links:
            visit(link)
        self._steps = []  # (child slot, parent slot or -1, origin, K, K^2, joint index)
        #: the chain as data, in topological order: (link, parent slot or -1, origin
        #: (4, 4), unit axis (3,), joint index in q or -1 for a fixed joint)
        self.chain: list[tuple[str, int, np.ndarray, np.ndarray, int]] = []
        slot = {name: i for i, name in enumerate(order)}
        for name in order:
            if name not in parent_joint:
                self._steps.append((slot[name], -1, np.eye(4), None, None, -1))
                self.chain.append((name, -1, np.eye(4), np.array([1.0, 0.0, 0.0]), -1))
                continue
            parent, origin, axis, index = parent_joint[name]
            k = skew(axis)
            self._steps.append((slot[name], slot[parent], origin, k, k @ k, index))
            self.chain.append((name, slot[parent], origin, axis, index))
        self._n = len(order)
        self._out = np.array([slot[name] for name in self.links])

    def poses(self, q: np.ndarray) -> np.ndarray:
        """(N, L, 4, 4) homogeneous world poses of ``links`` for postures (N, 29)."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        n = len(q)
        frames = np.empty((n, self._n, 4, 4))
        for child, parent, origin, k, k2, index in self._steps:
            base = np.broadcast_to(origin, (n, 4, 4)) if parent < 0 else (
                frames[:, parent] @ origin)
            if index < 0:
                frames[:, child] = base
                continue
            frames[:, child] = base @ joint_rotations(k, k2, q[:, index])
        return frames[:, self._out]
