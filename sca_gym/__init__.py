"""sca-gym: learned self-collision avoidance in joint space for the iCub humanoid.

Reproduces Koptev, Figueroa and Billard, "Real-Time Self-Collision Avoidance in Joint
Space for Humanoid Robots" (RA-L 2021) on the iCubGazeboV2_5 model of ``icub-models``.
"""

from .boundary import Boundary
from .joints import JOINT_GROUPS, JOINT_NAMES
from .labels import COLLIDED, NEAR
from .mesh_checker import MeshChecker
from .robot import ICub
from .safety_filter import SafetyFilter
from .submodels import SUBMODELS, Submodel, submodel

__all__ = [
    "Boundary",
    "COLLIDED",
    "ICub",
    "JOINT_GROUPS",
    "JOINT_NAMES",
    "MeshChecker",
    "NEAR",
    "SafetyFilter",
    "SUBMODELS",
    "Submodel",
    "submodel",
]
from . import envs as _envs  # noqa: E402,F401  (registers the Gymnasium environments)
from ._version import __version__  # noqa: E402,F401  (sca_gym.__version__)
