"""Collision geometry of the iCub links, in metres and in each link's frame.

Every link's ``<collision>`` elements (STL meshes in millimetres scaled by 0.001, and
the 1 mm thin boxes of the soles) are merged into one triangle mesh per link, expressed
in the link frame. Three nested representations are kept per link, each a superset of
the one before it in the sense of the distance lower bounds they give:

* a bounding sphere (centre, radius): ``|c_a - c_b| - r_a - r_b <= d_hull``;
* the convex hull (``fcl.Convex``): hull distance ``<= d_mesh``, since hulls contain
  the meshes;
* the full triangle mesh (``fcl.BVHModel``, OBBRSS): the exact distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import fcl
import numpy as np
import trimesh

from .robot import ICub


@dataclass
class LinkGeometry:
    """Triangle mesh of one link in its own frame, with its bounds.

    Attributes:
        name: URDF link name.
        vertices: (V, 3) float64, metres, link frame.
        faces: (F, 3) int.
        hull_vertices, hull_faces: convex hull of ``vertices``.
        center, radius: bounding sphere (m).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    hull_vertices: np.ndarray
    hull_faces: np.ndarray
    center: np.ndarray
    radius: float

    def bvh(self) -> fcl.BVHModel:
        model = fcl.BVHModel()
        model.beginModel(len(self.vertices), len(self.faces))
        model.addSubModel(self.vertices, self.faces)
        model.endModel()
        return model

    def convex(self) -> fcl.Convex:
        faces = np.hstack([np.full((len(self.hull_faces), 1), 3), self.hull_faces])
        return fcl.Convex(self.hull_vertices, len(self.hull_faces), faces.ravel())

    def trimesh(self) -> trimesh.Trimesh:
        return trimesh.Trimesh(self.vertices, self.faces, process=False)


def load_link_geometry(robot: ICub) -> dict[str, LinkGeometry]:
    """One :class:`LinkGeometry` per collision link of ``robot``, keyed by link name."""
    parts: dict[str, list[trimesh.Trimesh]] = {}
    for geom in robot.collision_geometry:
        if geom.kind == "mesh":
            mesh = trimesh.load(geom.path, force="mesh")
            mesh.apply_scale(geom.scale)
        else:
            mesh = trimesh.creation.box(extents=geom.size)
        mesh.apply_transform(geom.origin)
        parts.setdefault(geom.link, []).append(mesh)
    out = {}
    for name, meshes in parts.items():
        mesh = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        hull = mesh.convex_hull
        # A sphere around the vertex bounding box centre: cheap and conservative.
        center = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
        radius = float(np.linalg.norm(vertices - center, axis=1).max())
        out[name] = LinkGeometry(name, vertices, faces, np.asarray(hull.vertices, float),
                                 np.asarray(hull.faces, np.int64), center, radius)
    return out
