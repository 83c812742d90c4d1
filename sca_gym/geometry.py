"""Collision geometry of the iCub links, in metres and in each link's frame.

Every link's ``<collision>`` elements (STL meshes in millimetres scaled by 0.001, and
the 1 mm thin boxes of the soles) are merged into one triangle mesh per link, expressed
in the link frame. Three nested representations are kept per link, each a superset of
the one before it in the sense of the distance lower bounds they give:

* a bounding sphere (centre, radius): ``|c_a - c_b| - r_a - r_b <= d_hull``;
* the convex hull (``fcl.Convex``): hull distance ``<= d_mesh``, since hulls contain
  the meshes;
* the full triangle mesh (``fcl.BVHModel``, OBBRSS): the exact distance.

The *geometry* of the ground truth is a declared choice (:data:`GEOMETRIES`): the exact
meshes (the default, the truth of record), or the hands replaced by an envelope of
their own mesh, as in the paper authors' mesh set, whose hands are 8-vertex boxes:
its convex hull, or its bounding box in the hand frame. Both envelopes contain the
hand mesh, so they are conservative: a posture free for them is free for the meshes.

The ``paper`` geometry reproduces the authors' own hands: palm-sized boxes
(:data:`PAPER_PALM`), fingers and thumb left out, so it is *not* conservative. Their
box spans x -6.1..0.4, y -0.5..1.9, z 0.1..7.0 cm in their hand frame; our hand frame
has the fingers along +x (left hand; -x right), the thickness along y and the palm's
width along z, so the box is placed from 0.4 cm behind the wrist to 6.1 cm along the
fingers, at their y, and centred on the palm's width (the mesh below the thumb).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import fcl
import numpy as np
import trimesh

from .robot import ICub

#: ground-truth geometries: name -> what the hand links become
GEOMETRIES = {
    "exact": "every link as its triangle mesh",
    "hand-hull": "the hands as the convex hull of their mesh (fingers included)",
    "hand-box": "the hands as the bounding box of their mesh in the hand frame (8 vertices, "
                "as the authors' hands; fingers included, so conservative)",
    "paper": "the hands as the paper authors' palm-sized boxes (6.5 x 2.4 x 6.9 cm, fingers "
             "left out: not conservative); use with their 1 mm collided threshold",
}
#: the authors' palm box in our hand frames (m): along the fingers from the wrist, across
#: the palm's thickness (y), and its width (z), centred on the palm below the thumb
PAPER_PALM = {"along_fingers": (-0.004, 0.061), "y": (-0.005, 0.019), "width": 0.069,
              "thumb_above_z": 0.06}
HAND_LINKS = ("l_hand", "r_hand")


def check_geometry(geometry: str) -> str:
    if geometry not in GEOMETRIES:
        raise ValueError(f"unknown collision geometry {geometry!r}; one of "
                         f"{sorted(GEOMETRIES)}")
    return geometry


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


def _palm_box(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """Corners of :data:`PAPER_PALM` in a hand's frame (fingers along +x or -x)."""
    v = mesh.vertices
    sign = 1.0 if v[:, 0].max() > -v[:, 0].min() else -1.0
    a, b = PAPER_PALM["along_fingers"]
    along = sign * v[:, 0]
    palm = v[(along >= a) & (along <= b) & (v[:, 2] < PAPER_PALM["thumb_above_z"])]
    zc, half = 0.5 * (palm[:, 2].min() + palm[:, 2].max()), 0.5 * PAPER_PALM["width"]
    x0, x1 = sorted((sign * a, sign * b))
    y0, y1 = PAPER_PALM["y"]
    return np.array([x0, y0, zc - half]), np.array([x1, y1, zc + half])


def _envelope(mesh: trimesh.Trimesh, geometry: str) -> trimesh.Trimesh:
    if geometry == "hand-hull":
        return mesh.convex_hull
    if geometry == "paper":
        lo, hi = _palm_box(mesh)
    else:
        lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    box = trimesh.creation.box(extents=hi - lo)
    box.apply_translation(0.5 * (lo + hi))
    return box


def load_link_geometry(robot: ICub, geometry: str = "exact",
                       links: Iterable[str] | None = None) -> dict[str, LinkGeometry]:
    """One :class:`LinkGeometry` per collision link of ``robot`` (or of ``links`` only:
    the others' meshes are not read), keyed by link name, in the ground-truth
    ``geometry`` (:data:`GEOMETRIES`)."""
    check_geometry(geometry)
    wanted = None if links is None else set(links)
    parts: dict[str, list[trimesh.Trimesh]] = {}
    for geom in robot.collision_geometry:
        if wanted is not None and geom.link not in wanted:
            continue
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
        if geometry != "exact" and name in HAND_LINKS:
            mesh = _envelope(mesh, geometry)
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        hull = mesh.convex_hull
        # A sphere around the vertex bounding box centre: cheap and conservative.
        center = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
        radius = float(np.linalg.norm(vertices - center, axis=1).max())
        out[name] = LinkGeometry(name, vertices, faces, np.asarray(hull.vertices, float),
                                 np.asarray(hull.faces, np.int64), center, radius)
    return out
