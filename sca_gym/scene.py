"""FCL scene of the iCub's collision links at one posture, with distance bounds.

A :class:`CollisionScene` owns one set of FCL objects (they are not picklable: build one
per process) and answers, for link pairs at the current posture:

* :meth:`lower_bounds`: bounding-sphere bounds for many pairs at once (numpy);
* :meth:`hull_distance`: convex-hull distance, a lower bound of the mesh distance;
* :meth:`mesh_distance`: the exact triangle-mesh distance;
* :meth:`vertex_bound`: an upper bound of it, the smallest distance between mesh
  vertices near the hulls' closest points (any two surface points are at least the
  mesh distance apart), which lets a label be decided without the exact distance.

FCL reports 0, not a negative penetration depth, for overlapping triangle meshes, so
every distance here is >= 0 and "in contact" reads as 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import fcl
import numpy as np

from .geometry import load_link_geometry
from .robot import ICub

# GJK on the hulls converges to about 1e-6 m; the bound is lowered by this much so that
# it stays a lower bound of the mesh distance.
HULL_TOLERANCE = 1e-5
VERTEX_CANDIDATES = 16  #: vertices per mesh tried by :meth:`CollisionScene.vertex_bound`


def _transform(pose: np.ndarray) -> fcl.Transform:
    return fcl.Transform(pose[:3, :3], pose[:3, 3])


class CollisionScene:
    """The collision links of ``robot`` placed at a posture (fixed base)."""

    def __init__(self, robot: ICub, links: Sequence[str] | None = None,
                 geometry: str = "exact") -> None:
        self.robot = robot
        self.geometry = geometry
        geometry = load_link_geometry(robot, geometry)
        self.links: tuple[str, ...] = tuple(links or robot.collision_links)
        self.index = {name: i for i, name in enumerate(self.links)}
        geoms = [geometry[name] for name in self.links]
        self._mesh = [fcl.CollisionObject(g.bvh()) for g in geoms]
        self._hull = [fcl.CollisionObject(g.convex()) for g in geoms]
        self._center = np.array([g.center for g in geoms])
        self._radius = np.array([g.radius for g in geoms])
        self.n_triangles = {g.name: len(g.faces) for g in geoms}
        self._vertices = [g.vertices for g in geoms]
        self._trees: dict[int, object] = {}  # per link, built on first use
        # Transforms are pushed to FCL lazily: only objects a query touches pay for it.
        self._stamp = 0
        self._mesh_stamp = np.full(len(geoms), -1)
        self._hull_stamp = np.full(len(geoms), -1)
        self.q = robot.zero()
        self.poses = np.tile(np.eye(4), (len(geoms), 1, 1))
        self.centers = self._center.copy()
        self._transforms: dict[int, fcl.Transform] = {}

    def set_posture(self, q: np.ndarray) -> None:
        """Place the links at posture ``q`` (29,), radians, already validated."""
        self.q = q
        self.poses = self.robot.fixed.link_poses(q, self.links)
        self.centers = np.einsum("lij,lj->li", self.poses[:, :3, :3], self._center)
        self.centers += self.poses[:, :3, 3]
        self._stamp += 1
        self._transforms: dict[int, fcl.Transform] = {}

    def _placed(self, objects: list, stamps: np.ndarray, i: int):
        if stamps[i] != self._stamp:
            tf = self._transforms.get(i)
            if tf is None:  # one Transform per link and posture, for hull and mesh
                tf = self._transforms[i] = _transform(self.poses[i])
            objects[i].setTransform(tf)
            stamps[i] = self._stamp
        return objects[i]

    def lower_bounds(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Bounding-sphere lower bounds of the distance for pairs (a[k], b[k]) (m)."""
        gap = self.centers[a] - self.centers[b]
        gap = np.sqrt(np.einsum("ij,ij->i", gap, gap))
        return np.maximum(gap - self._radius[a] - self._radius[b], 0.0)

    def hull_distance(self, a: int, b: int) -> float:
        """Lower bound of the mesh distance of links a and b from their convex hulls (m)."""
        d = fcl.distance(self._placed(self._hull, self._hull_stamp, a),
                         self._placed(self._hull, self._hull_stamp, b))
        return max(float(d) - HULL_TOLERANCE, 0.0)

    def vertex_bound(self, a: int, b: int, k: int = VERTEX_CANDIDATES) -> float:
        """Upper bound of the mesh distance of links a and b (m): the closest pair among
        the ``k`` vertices of each mesh nearest to the other hull's closest point."""
        request = fcl.DistanceRequest(enable_nearest_points=True)
        result = fcl.DistanceResult()
        fcl.distance(self._placed(self._hull, self._hull_stamp, a),
                     self._placed(self._hull, self._hull_stamp, b), request, result)
        pa, pb = result.nearest_points
        near_a = self._near_vertices(a, pb, k)
        near_b = self._near_vertices(b, pa, k)
        gap = near_a[:, None, :] - near_b[None, :, :]
        return float(np.sqrt(np.min(np.einsum("ijk,ijk->ij", gap, gap))))

    def _near_vertices(self, link: int, point: np.ndarray, k: int) -> np.ndarray:
        """World positions of the ``k`` vertices of ``link`` nearest to ``point``."""
        tree = self._trees.get(link)
        if tree is None:
            from scipy.spatial import cKDTree

            tree = self._trees[link] = cKDTree(self._vertices[link])
        rotation, origin = self.poses[link, :3, :3], self.poses[link, :3, 3]
        # (a box link has only 8 vertices: ask for no more than there are)
        _, index = tree.query((np.asarray(point) - origin) @ rotation,
                              min(k, len(self._vertices[link])))
        return self._vertices[link][np.atleast_1d(index)] @ rotation.T + origin

    def mesh_distance(self, a: int, b: int) -> float:
        """Exact distance between the triangle meshes of links a and b (m); 0 on contact."""
        oa = self._placed(self._mesh, self._mesh_stamp, a)
        ob = self._placed(self._mesh, self._mesh_stamp, b)
        # Contact is ~1000x cheaper to detect than a distance is to compute.
        if fcl.collide(oa, ob, fcl.CollisionRequest(), fcl.CollisionResult()):
            return 0.0
        return max(float(fcl.distance(oa, ob)), 0.0)
