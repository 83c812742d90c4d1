"""The iCub humanoid as loaded from the ``icub-models`` package.

:class:`ICub` reads the URDF once and exposes what the rest of the library needs: the
29 controlled joints with their limits, normalisation to the unit cube used as network
features, the collision geometry of every link, the kinematic tree (for adjacency),
and Pinocchio kinematics for a fixed and a floating base.
"""

from __future__ import annotations

import hashlib
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property

import icub_models
import numpy as np

from .checks import as_batch, check_limits
from .io import write_text
from .joints import HELD_JOINTS, JOINT_NAMES, MIRROR_FLIPPED, mirror_name
from .kinematics import Kinematics

DEFAULT_MODEL = "iCubGazeboV2_5"


def _origin_matrix(element: ET.Element | None) -> np.ndarray:
    """Homogeneous matrix of a URDF ``<origin xyz rpy>`` (fixed-axis roll, pitch, yaw)."""
    out = np.eye(4)
    if element is None:
        return out
    xyz = np.array([float(v) for v in element.get("xyz", "0 0 0").split()])
    r, p, y = (float(v) for v in element.get("rpy", "0 0 0").split())
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    out[:3, :3] = np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])
    out[:3, 3] = xyz
    return out


@dataclass(frozen=True)
class CollisionGeometry:
    """One ``<collision>`` element of a link.

    Attributes:
        link: URDF link name.
        kind: ``"mesh"`` or ``"box"``.
        origin: (4, 4) pose of the geometry in the link frame.
        path: absolute mesh file path (meshes only).
        scale: (3,) mesh scale (the iCub's STL files are in millimetres, scale 0.001).
        size: (3,) box edge lengths in metres (boxes only).
    """

    link: str
    kind: str
    origin: np.ndarray
    path: str | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    size: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class URDFJoint:
    name: str
    kind: str
    parent: str
    child: str


class ICub:
    """The iCub humanoid: joints, limits, collision geometry and kinematics.

    Args:
        model: an iCub model of ``icub-models`` (``icub_models.get_robot_names()``);
            the library is built and its models are learned for ``iCubGazeboV2_5``.

    Attributes:
        joint_names: the 29 controlled joints, see :data:`sca_gym.joints.JOINT_NAMES`.
        lower, upper: (29,) joint limits in radians, from the URDF.
    """

    def __init__(self, model: str = DEFAULT_MODEL) -> None:
        available = sorted(icub_models.get_robot_names())
        if model not in available:
            raise ValueError(f"unknown iCub model '{model}'; the installed icub-models "
                             "provides: " + ", ".join(available))
        self.model_name = model
        self.urdf_path = str(icub_models.get_model_file(model))
        # package://iCub/... resolves against <prefix>/share
        self.package_dir = os.path.dirname(os.path.dirname(icub_models.get_models_path()))
        root = ET.parse(self.urdf_path).getroot()
        self.urdf_joints = tuple(
            URDFJoint(j.get("name"), j.get("type"), j.find("parent").get("link"),
                      j.find("child").get("link"))
            for j in root.findall("joint")
        )
        limits = {}
        for j in root.findall("joint"):
            if j.get("type") in ("revolute", "prismatic"):
                lim = j.find("limit")
                limits[j.get("name")] = (float(lim.get("lower")), float(lim.get("upper")))
        missing = [n for n in (*JOINT_NAMES, *HELD_JOINTS) if n not in limits]
        if missing:
            raise ValueError(f"model '{model}' lacks the iCub joints {missing}; sca-gym "
                             "needs the 32 revolute joints of the iCub v2 family")
        self.joint_names: tuple[str, ...] = JOINT_NAMES
        self.lower = np.array([limits[n][0] for n in JOINT_NAMES])
        self.upper = np.array([limits[n][1] for n in JOINT_NAMES])
        self.collision_geometry = tuple(self._parse_collisions(root))
        self.collision_links: tuple[str, ...] = tuple(
            dict.fromkeys(g.link for g in self.collision_geometry))

    # -- URDF ----------------------------------------------------------------------------
    def _parse_collisions(self, root: ET.Element):
        for link in root.findall("link"):
            for coll in link.findall("collision"):
                geom = coll.find("geometry")[0]
                origin = _origin_matrix(coll.find("origin"))
                if geom.tag == "mesh":
                    filename = geom.get("filename")
                    path = os.path.join(self.package_dir, filename.removeprefix("package://"))
                    scale = tuple(float(s) for s in geom.get("scale", "1 1 1").split())
                    yield CollisionGeometry(link.get("name"), "mesh", origin, path, scale)
                elif geom.tag == "box":
                    size = tuple(float(s) for s in geom.get("size").split())
                    yield CollisionGeometry(link.get("name"), "box", origin, size=size)
                else:
                    raise ValueError(f"link '{link.get('name')}': unsupported collision "
                                     f"geometry <{geom.tag}>")

    @cached_property
    def model_hash(self) -> str:
        """SHA-256 over the URDF and every collision mesh file: identifies the exact
        robot a dataset or a learned model was made for."""
        digest = hashlib.sha256()
        with open(self.urdf_path, "rb") as fh:
            digest.update(fh.read())
        for path in sorted({g.path for g in self.collision_geometry if g.path}):
            digest.update(os.path.basename(path).encode())
            with open(path, "rb") as fh:
                digest.update(fh.read())
        return digest.hexdigest()

    def resolved_urdf(self) -> str:
        """Path of a copy of the URDF whose ``package://`` mesh paths are absolute, for
        tools that do not resolve ROS packages (PyBullet). Written into the temporary
        directory, atomically, once per model and install of its package: a copy that
        names another install's meshes (another environment's, perhaps since removed)
        is written again."""
        import tempfile

        folder = os.path.join(tempfile.gettempdir(), "sca-gym")
        path = os.path.join(folder, f"{self.model_name}-{self.model_hash[:16]}.urdf")
        with open(self.urdf_path) as fh:
            text = fh.read().replace("package://", self.package_dir + os.sep)
        if os.path.exists(path):
            with open(path) as fh:
                if fh.read() == text:
                    return path
        os.makedirs(folder, exist_ok=True)
        write_text(text, path)
        return path

    # -- joints --------------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def index(self, names: str | tuple[str, ...] | list[str]) -> np.ndarray | int:
        """Index (or indices) of joints in :attr:`joint_names`; ValueError naming a joint
        this robot does not have."""
        single = isinstance(names, str)
        unknown = [n for n in ([names] if single else names) if n not in self.joint_names]
        if unknown:
            raise ValueError(f"unknown joint(s) {unknown}; the {self.n_joints} joints are "
                             f"{', '.join(self.joint_names)}")
        if single:
            return self.joint_names.index(names)
        return np.array([self.joint_names.index(n) for n in names], dtype=int)

    def check_posture(self, q: object, clip: bool = False) -> np.ndarray:
        """Validated float64 copy of ``q`` (29,) or (N, 29), in radians.

        Raises:
            ValueError: wrong shape, NaN or inf, or a joint outside its limits (naming
                the joint), unless ``clip`` is true, in which case ``q`` is clipped.
        """
        arr, single = as_batch(q, self.n_joints)
        if clip:
            arr = np.clip(arr, self.lower, self.upper)
        else:
            check_limits(arr, self.lower, self.upper, self.joint_names)
            arr = arr.copy()
        return arr[0] if single else arr

    def normalize(self, q: object, clip: bool = False) -> np.ndarray:
        """Features ``x = (q - lower) / (upper - lower)`` in [0, 1], same shape as ``q``."""
        q = self.check_posture(q, clip)
        return (q - self.lower) / (self.upper - self.lower)

    def denormalize(self, x: object) -> np.ndarray:
        """Postures in radians from features in [0, 1], (29,) or (N, 29)."""
        arr, single = as_batch(x, self.n_joints, "x")
        if np.any(arr < -1e-9) or np.any(arr > 1 + 1e-9):
            raise ValueError("x must lie in [0, 1] (normalised joint positions)")
        q = self.lower + arr * (self.upper - self.lower)
        return q[0] if single else q

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """``n`` postures drawn uniformly within the joint limits, (n, 29)."""
        rng = np.random.default_rng(rng)
        return self.lower + rng.random((n, self.n_joints)) * (self.upper - self.lower)

    def zero(self) -> np.ndarray:
        """The zero posture (29,): every joint at 0 rad, or at its nearest limit where 0 is
        outside its range (the elbows, whose range starts at 15 deg). It self-collides:
        forearm and hand against the hip."""
        return np.clip(np.zeros(self.n_joints), self.lower, self.upper)

    def mirror(self, q: object) -> np.ndarray:
        """Left/right mirror image of postures (29,) or (N, 29): limbs swap sides and
        torso roll and yaw change sign. Valid because the limits are symmetric."""
        arr, single = as_batch(q, self.n_joints)
        perm = np.array([self.joint_names.index(mirror_name(n)) for n in self.joint_names])
        out = arr[:, perm].copy()
        out[:, self.index(MIRROR_FLIPPED)] *= -1.0
        return out[0] if single else out

    # -- kinematics ----------------------------------------------------------------------
    @cached_property
    def fixed(self) -> Kinematics:
        """Fixed-base kinematics: the root link at the world origin."""
        return Kinematics(self.urdf_path, self.joint_names, self.lower, self.upper)

    @cached_property
    def floating(self) -> Kinematics:
        """Floating-base kinematics: ``q`` = base pose (7) + joints (29)."""
        return Kinematics(self.urdf_path, self.joint_names, self.lower, self.upper,
                          floating_base=True)

    def summary(self) -> str:
        """Human-readable table of joints and limits."""
        lines = [f"iCub model {self.model_name}  ({self.n_joints} controlled joints; "
                 f"neck held at 0)", f"URDF {self.urdf_path}",
                 f"{'#':>3}  {'joint':<18}{'lower [rad]':>12}{'upper [rad]':>12}"]
        for i, (n, lo, hi) in enumerate(zip(self.joint_names, self.lower, self.upper,
                                            strict=True)):
            lines.append(f"{i:>3}  {n:<18}{lo:>12.4f}{hi:>12.4f}")
        return "\n".join(lines)
