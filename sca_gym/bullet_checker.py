"""Self-collision distances from PyBullet's ``getClosestPoints``, for comparison.

PyBullet is what many robotics users would reach for. It loads the iCub URDF with
fixed joints merged (``URDF_MERGE_FIXED_LINKS``; the unmerged 212-link model breaks its
state queries), so each of our links is part of a merged rigid body, and it collides
the convex hulls of the STL meshes, not the triangles: distances are approximate
(usually smaller than the exact mesh distance, hulls being larger than meshes).
Merging also fuses links that we check separately: ``l_upper_arm`` becomes part of the
``l_shoulder_3`` body, so "chest vs upper arm" turns into "chest vs shoulder_3 + upper
arm", which touch at the joint. The benchmark measures how approximate all this is,
against :class:`MeshChecker`.
"""

from __future__ import annotations

import numpy as np

from .silence import silenced

with silenced():  # pybullet prints its build time on import
    import pybullet

from .collision_pairs import load_pairs, rigid_bodies
from .labels import NEAR
from .robot import ICub
from .submodels import SUBMODELS


class BulletChecker:
    """Minimum distance per submodel from PyBullet (DIRECT, fixed base).

    Distances at or above ``cutoff`` are reported as ``cutoff``: PyBullet only returns
    points closer than the query distance."""

    def __init__(self, robot: ICub | None = None, cutoff: float = NEAR) -> None:
        self.robot = robot or ICub()
        self.cutoff = cutoff
        urdf = self.robot.resolved_urdf()
        with silenced():
            self.client = pybullet.connect(pybullet.DIRECT)
            self.body = pybullet.loadURDF(urdf, useFixedBase=True,
                                          flags=pybullet.URDF_MERGE_FIXED_LINKS,
                                          physicsClientId=self.client)
        link_index, self._joints = {}, []
        base = pybullet.getBodyInfo(self.body, physicsClientId=self.client)[0].decode()
        link_index[base] = -1
        joint_index = {}
        for i in range(pybullet.getNumJoints(self.body, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.body, i, physicsClientId=self.client)
            joint_index[info[1].decode()] = i
            link_index[info[12].decode()] = i
        self._joints = [joint_index[n] for n in self.robot.joint_names]
        body = rigid_bodies(self.robot)
        self.pairs = {}
        for k, pairs in load_pairs(self.robot).items():
            merged = {tuple(sorted((link_index[body[a]], link_index[body[b]])))
                      for a, b in pairs}
            self.pairs[k] = sorted(p for p in merged if p[0] != p[1])

    def set_posture(self, q: np.ndarray) -> None:
        for j, v in zip(self._joints, q, strict=True):
            pybullet.resetJointState(self.body, j, float(v), physicsClientId=self.client)

    def distances(self, q: object, clip: bool = False) -> np.ndarray:
        """Minimum distance per submodel (m, clipped to [0, cutoff]), (10,) or (N, 10)."""
        q = self.robot.check_posture(q, clip)
        if q.ndim == 2:
            return np.array([self.distances(row) for row in q])
        self.set_posture(q)
        out = np.full(len(SUBMODELS), self.cutoff)
        for j, sm in enumerate(SUBMODELS):
            for a, b in self.pairs[sm.number]:
                points = pybullet.getClosestPoints(self.body, self.body, self.cutoff, a, b,
                                                   physicsClientId=self.client)
                for p in points:
                    out[j] = min(out[j], max(p[8], 0.0))
        return out

    def close(self) -> None:
        if pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)
