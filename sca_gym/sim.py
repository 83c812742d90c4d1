"""One thin PyBullet wrapper around the iCub: load, pose, contacts, colours, camera.

PyBullet cannot query the iCub's full 212-link model, so the URDF is loaded with fixed
joints merged (``URDF_MERGE_FIXED_LINKS``): each PyBullet link is one rigid body of
:func:`sca_gym.collision_pairs.rigid_bodies`, named after its root URDF link. The base
is fixed; joints are set kinematically (``resetJointState``), never simulated, so a
posture is exactly what was asked.

Self-contact here is PyBullet's own (convex hulls of the collision meshes) between
links that are not *adjacent*: two links are adjacent when they are the same rigid
body, parent and child, or within ``skip`` joints on one chain; meshes at the joints
overlap there by design (see ``../shared`` notes). It is the independent ground truth
of the environments, not the learned model.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from .collision_pairs import rigid_bodies
from .io import save_figure
from .robot import ICub
from .silence import silenced

with silenced():  # pybullet prints its build time on import
    import pybullet

RED = (1.0, 0.0, 0.0, 1.0)
TARGET = (0.1, 0.75, 0.2, 0.9)  #: target markers: green
BOX = (0.85, 0.6, 0.2, 1.0)  #: the pick-up box
LIGHT = (0.85, 0.85, 0.85, 1.0)
DARK = (0.35, 0.4, 0.45, 1.0)
#: Camera framing the whole robot from its front-left (metres, degrees), base at rest.
CAMERA = {"distance": 1.4, "yaw": -120.0, "pitch": -15.0, "target": (0.0, 0.0, -0.15)}


class ICubSim:
    """A fixed-base iCub in its own PyBullet client.

    Args:
        robot: the model to load.
        gui: open the PyBullet GUI (needs a display) instead of DIRECT.
        skip: links at most this many joints apart on one chain count as adjacent.
    """

    def __init__(self, robot: ICub | None = None, gui: bool = False, skip: int = 3) -> None:
        self.robot = robot or ICub()
        with silenced():
            mode = pybullet.GUI if gui else pybullet.DIRECT
            self.client = pybullet.connect(mode)
            if self.client < 0:
                raise RuntimeError("could not connect to PyBullet"
                                   + (" GUI: is there a display?" if gui else ""))
            self.body = pybullet.loadURDF(self.robot.resolved_urdf(), useFixedBase=True,
                                          flags=(pybullet.URDF_MERGE_FIXED_LINKS
                                                 | pybullet.URDF_USE_SELF_COLLISION),
                                          physicsClientId=self.client)
        self.gui = gui
        c = self.client
        base = pybullet.getBodyInfo(self.body, physicsClientId=c)[0].decode()
        self.link_index: dict[str, int] = {base: -1}
        joint_index, parent = {}, {-1: None}
        for i in range(pybullet.getNumJoints(self.body, physicsClientId=c)):
            info = pybullet.getJointInfo(self.body, i, physicsClientId=c)
            joint_index[info[1].decode()] = i
            self.link_index[info[12].decode()] = i
            parent[i] = info[16]
        self.link_names = {i: n for n, i in self.link_index.items()}
        self.joints = np.array([joint_index[n] for n in self.robot.joint_names])
        self._joint_list = self.joints.tolist()
        self._body_of = rigid_bodies(self.robot)
        self._adjacent = self._adjacency(parent, skip)
        # self_contacts drops these pairs; filtered out of PyBullet's broad phase, their
        # narrow phase (adjacent links touch in every posture) is not computed at all:
        # the same contacts, 7x faster (0.8 against 5.9 ms a query, 400 random postures)
        for a, b in self._adjacent:
            pybullet.setCollisionFilterPair(self.body, self.body, a, b, 0,
                                            physicsClientId=c)
        # The URDF paints some links dark red; a neutral palette keeps red for contacts.
        self._default_rgba = {}
        for shape in pybullet.getVisualShapeData(self.body, physicsClientId=c):
            dark = shape[7][0] < 0.8
            self._default_rgba[shape[1]] = DARK if dark else LIGHT
            pybullet.changeVisualShape(self.body, shape[1], rgbaColor=list(
                self._default_rgba[shape[1]]), physicsClientId=c)
        self._painted: set[int] = set()
        self._markers: dict[str, int] = {}

    @staticmethod
    def _adjacency(parent: dict[int, int | None], skip: int) -> set[tuple[int, int]]:
        pairs = set()
        for link in parent:
            a, steps = link, 0
            while parent.get(a) is not None and steps < skip:
                a, steps = parent[a], steps + 1
                pairs.add((min(a, link), max(a, link)))
        return pairs

    # -- posture ----------------------------------------------------------------------------
    def set_posture(self, q: np.ndarray) -> None:
        """Put the 29 joints at ``q`` (radians, already validated)."""
        # one call for the 29 joints (11x faster than a resetJointState each)
        pybullet.resetJointStatesMultiDof(self.body, self._joint_list,
                                          targetValues=np.asarray(q, float).reshape(-1, 1).tolist(),
                                          physicsClientId=self.client)

    def set_base(self, position: Sequence[float], quaternion: Sequence[float]) -> None:
        """Place the (fixed) base: position (3,) m, quaternion (x, y, z, w)."""
        pybullet.resetBasePositionAndOrientation(self.body, list(position), list(quaternion),
                                                 physicsClientId=self.client)

    def posture(self) -> np.ndarray:
        """Current 29 joint angles (rad)."""
        states = pybullet.getJointStates(self.body, self.joints.tolist(),
                                         physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def link_position(self, link: str) -> np.ndarray:
        """World position (3,) of a URDF link's rigid body frame origin (the merged link)."""
        i = self.link_index[self._body_of.get(link, link)]
        if i == -1:
            return np.array(pybullet.getBasePositionAndOrientation(
                self.body, physicsClientId=self.client)[0])
        return np.array(pybullet.getLinkState(self.body, i, computeForwardKinematics=True,
                                              physicsClientId=self.client)[4])

    # -- self-contact --------------------------------------------------------------------
    def self_contacts(self) -> list[tuple[str, str]]:
        """Pairs of non-adjacent links in contact at the current posture (sorted names):
        touching or penetrating. PyBullet also reports points a few mm apart (within its
        contact threshold, with a positive contactDistance); those are not contacts."""
        pybullet.performCollisionDetection(physicsClientId=self.client)
        points = pybullet.getContactPoints(self.body, self.body, physicsClientId=self.client)
        found = set()
        for p in points:
            a, b = sorted((p[3], p[4]))
            if p[8] <= 0.0 and a != b and (a, b) not in self._adjacent:
                found.add(tuple(sorted((self.link_names[a], self.link_names[b]))))
        return sorted(found)

    # -- pictures --------------------------------------------------------------------------
    def paint(self, links: Iterable[str], rgba: Sequence[float] = RED) -> None:
        """Colour the rigid bodies holding ``links`` (URDF names); others get their own
        colours back."""
        wanted = {self.link_index[self._body_of.get(n, n)] for n in links}
        for i in self._painted - wanted:
            pybullet.changeVisualShape(self.body, i, rgbaColor=list(
                self._default_rgba.get(i, LIGHT)), physicsClientId=self.client)
        for i in wanted:
            pybullet.changeVisualShape(self.body, i, rgbaColor=list(rgba),
                                       physicsClientId=self.client)
        self._painted = wanted

    def show_marker(self, name: str, position: Sequence[float], *, radius: float = 0.03,
                    half_extents: Sequence[float] | None = None,
                    rgba: Sequence[float] = TARGET) -> None:
        """Place the visual-only marker ``name`` at ``position`` (3,) m, world frame: a
        sphere of ``radius``, or a box of ``half_extents``. Made on first use; it has no
        collision shape and no mass, so no contact query and no physics sees it."""
        c = self.client
        body = self._markers.get(name)
        if body is None:
            if half_extents is None:
                shape = pybullet.createVisualShape(pybullet.GEOM_SPHERE, radius=radius,
                                                   rgbaColor=list(rgba), physicsClientId=c)
            else:
                shape = pybullet.createVisualShape(pybullet.GEOM_BOX,
                                                   halfExtents=list(half_extents),
                                                   rgbaColor=list(rgba), physicsClientId=c)
            body = self._markers[name] = pybullet.createMultiBody(
                baseMass=0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=shape,
                basePosition=list(map(float, position)), physicsClientId=c)
        else:
            pybullet.resetBasePositionAndOrientation(body, list(map(float, position)),
                                                     [0, 0, 0, 1], physicsClientId=c)

    @property
    def markers(self) -> dict[str, int]:
        """PyBullet body ids of the markers shown so far, by name."""
        return dict(self._markers)

    def camera_image(self, width: int = 480, height: int = 480,
                     camera: dict | None = None) -> np.ndarray:
        """RGB frame (height, width, 3) uint8 from the CPU renderer."""
        cam = {**CAMERA, **(camera or {})}
        c = self.client
        view = pybullet.computeViewMatrixFromYawPitchRoll(
            cam["target"], cam["distance"], cam["yaw"], cam["pitch"], 0.0, 2,
            physicsClientId=c)
        proj = pybullet.computeProjectionMatrixFOV(50.0, width / height, 0.05, 10.0,
                                                   physicsClientId=c)
        _, _, rgba, _, _ = pybullet.getCameraImage(width, height, view, proj,
                                                   renderer=pybullet.ER_TINY_RENDERER,
                                                   physicsClientId=c)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3]

    def close(self) -> None:
        if pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)


def save_posture_png(path: str, q: np.ndarray, highlight: Iterable[str] = (),
                     robot: ICub | None = None, title: str | None = None,
                     sim: ICubSim | None = None,
                     box: tuple[Sequence[float], Sequence[float]] | None = None) -> str:
    """Render posture ``q`` with the ``highlight`` links (URDF names) in red to a PNG;
    ``box = (centre, half_extents)`` (m, world frame) draws a box there (the pick-up
    box).

    ``q`` is (29,) joints with the base at rest, or a floating-base configuration (36,)
    (base position, quaternion x y z w, joints) as the IK returns; the camera then
    follows the base's heading so that the robot is seen from its front-left."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    own = sim is None
    sim = sim or ICubSim(robot)
    q = np.asarray(q, dtype=float)
    camera, base = {}, None
    if q.shape == (36,):
        base, q = q[:7], q[7:]
        x, y, z, w = base[3:7]
        heading = np.degrees(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
        camera = {"yaw": CAMERA["yaw"] + heading, "target": tuple(base[:3] + [0, 0, -0.3])}
    try:
        if base is not None:
            sim.set_base(base[:3], base[3:7])
        sim.set_posture(sim.robot.check_posture(q, clip=True))
        sim.paint(highlight)
        if box is not None:
            sim.show_marker("box", box[0], half_extents=box[1], rgba=BOX)
        image = sim.camera_image(camera=camera)
    finally:
        if own:
            sim.close()
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.imshow(image)
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    return save_figure(fig, path, dpi=100, bbox_inches="tight")
