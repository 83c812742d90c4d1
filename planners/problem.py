"""Joint-space planning problems for OMPL over a chosen set of the iCub's 29 joints.

A :class:`JointSpaceProblem` is a ``RealVectorStateSpace`` over the planned joints
(bounds: their URDF limits), the other joints held at a fixed posture, and an
``og.SimpleSetup`` whose validity checker and motion validator come from a
:class:`~sca_gym.planners.validity.Checker` (learned Gamma or exact meshes).

OMPL 2.0.1 nanobind quirks this module works around (see the project notes):
states from ``space.allocState()`` are never freed by hand, ``pdef.getStartState`` is
never touched from Python (its wrapper frees the problem's own state: a crash at exit;
planners read the query through ``getPlannerInputStates()``), and every OMPL object
handed to C++ is kept referenced here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from sca_gym.checks import check_number
from sca_gym.joints import JOINT_GROUPS
from sca_gym.postures import posture
from sca_gym.robot import ICub

#: Joint sets by name: both arms (14), upper body (17), whole body (29).
PRESETS: dict[str, tuple[str, ...]] = {
    "arms": ("left_arm", "right_arm"),
    "upper_body": ("torso", "left_arm", "right_arm"),
    "whole_body": ("torso", "left_leg", "right_leg", "left_arm", "right_arm"),
}


class JointSpaceProblem:
    """An OMPL problem over the joints of ``preset`` (or an explicit list of names).

    Args:
        robot: the iCub.
        joints: a key of :data:`PRESETS`, or joint names.
        hold: posture (29,) of the joints not planned (default: "home").
        resolution: OMPL's state validity checking resolution, as a fraction of the
            space's maximum extent (used by discrete motion checks).
    """

    def __init__(self, robot: ICub | None = None, joints: str | Sequence[str] = "arms",
                 hold: np.ndarray | None = None, resolution: float = 0.005) -> None:
        self.robot = robot or ICub()
        if isinstance(joints, str):
            if joints not in PRESETS:
                raise ValueError(f"unknown joint preset '{joints}'; presets: "
                                 f"{sorted(PRESETS)} (or pass joint names)")
            self.preset = joints
            names = [j for g in PRESETS[joints] for j in JOINT_GROUPS[g]]
        else:
            self.preset, names = "custom", list(joints)
            if not names or len(set(names)) != len(names):
                raise ValueError(f"joints must be distinct joint names, at least one; got "
                                 f"{names}")
        self.joints = np.array(sorted(self.robot.index(names)), dtype=int)
        self.names = tuple(self.robot.joint_names[i] for i in self.joints)
        self.hold = (posture("home", self.robot) if hold is None
                     else self.robot.check_posture(hold)).copy()
        self.lower = self.robot.lower[self.joints]
        self.upper = self.robot.upper[self.joints]
        self.dim = len(self.joints)
        self.space = ob.RealVectorStateSpace(self.dim)
        bounds = ob.RealVectorBounds(self.dim)
        for i in range(self.dim):
            bounds.setLow(i, float(self.lower[i]))
            bounds.setHigh(i, float(self.upper[i]))
        self.space.setBounds(bounds)
        self.resolution = check_number("resolution", resolution, positive=True)
        if self.resolution >= 1:
            raise ValueError(f"resolution is a fraction of the space's extent, < 1; got "
                             f"{resolution!r}")
        self._keep: list = []  # OMPL objects owned by C++ must outlive it

    # -- conversions ------------------------------------------------------------------------
    def full(self, x: np.ndarray) -> np.ndarray:
        """Posture (29,) or (N, 29) from planned joints (dim,) or (N, dim)."""
        x = np.asarray(x, dtype=float)
        out = np.array(np.broadcast_to(self.hold, x.shape[:-1] + (29,)))
        out[..., self.joints] = x
        return out

    def submodels(self) -> tuple[int, ...]:
        """Submodels whose joints include a planned joint (the others cannot change)."""
        from sca_gym.submodels import SUBMODELS

        planned = set(self.joints.tolist())
        return tuple(sm.number for sm in SUBMODELS if planned & set(sm.features.tolist()))

    @property
    def max_extent(self) -> float:
        """Diagonal of the joint box (rad): OMPL's maximum extent of this space."""
        return float(np.linalg.norm(self.upper - self.lower))

    def reduce(self, q: np.ndarray) -> np.ndarray:
        """Planned joints of postures (29,) or (N, 29)."""
        return np.asarray(q, dtype=float)[..., self.joints]

    def to_array(self, state) -> np.ndarray:
        return np.array([state[i] for i in range(self.dim)])

    def to_state(self, x: np.ndarray, state=None):
        """An OMPL state (allocated from the space unless given) holding ``x``."""
        state = state if state is not None else self.space.allocState()
        for i, v in enumerate(np.asarray(x, dtype=float)):
            state[i] = float(v)
        return state

    def path_array(self, path: og.PathGeometric) -> np.ndarray:
        """Waypoints (K, 29) of an OMPL path."""
        return self.full(np.array([self.to_array(path.getState(i))
                                   for i in range(path.getStateCount())]))

    def path_from_array(self, si: ob.SpaceInformation, waypoints: np.ndarray
                        ) -> og.PathGeometric:
        path = og.PathGeometric(si)
        for x in waypoints:
            path.append(self.to_state(x))
        return path

    # -- set-up -------------------------------------------------------------------------------
    def simple_setup(self, validity) -> og.SimpleSetup:
        """A fresh ``og.SimpleSetup`` with the validity checker and motion validator of
        ``validity`` (:mod:`sca_gym.planners.validity`) installed; one per query."""
        ss = og.SimpleSetup(self.space)
        si = ss.getSpaceInformation()
        svc = validity.validity_checker(si)
        ss.setStateValidityChecker(svc)
        mv = validity.motion_validator(si)
        if mv is not None:
            si.setMotionValidator(mv)
        si.setStateValidityCheckingResolution(self.resolution)
        self._keep += [ss, svc, mv]
        return ss

    def query_hold(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The held posture (29,) of a query: the start's joints that are not planned
        when the start is a posture (29,), else :attr:`hold`; ValueError when the goal is
        a posture whose held joints differ from the start's."""
        held = np.setdiff1d(np.arange(29), self.joints)
        hold = self.hold.copy()
        given = [np.asarray(q, dtype=float) for q in (start, goal)]
        if given[0].shape == (29,):
            hold[held] = given[0][held]
        if given[1].shape == (29,):
            diff = held[np.abs(given[1][held] - hold[held]) > 1e-9]
            if diff.size:
                j = int(diff[0])
                raise ValueError(
                    f"the goal holds {self.robot.joint_names[j]} at {given[1][j]:.4f} rad "
                    f"but the start at {hold[j]:.4f}: a {self.preset} problem does not "
                    f"plan the {diff.size} joint(s) where they differ; plan them too "
                    "(a larger preset or joint list) or give both the same values")
        return self.robot.check_posture(hold)

    def check_query(self, validity, start: np.ndarray, goal: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Validated planned-joint vectors of a start and goal given as (29,) postures
        or (dim,) vectors; ValueError when either is in collision for ``validity``."""
        out = []
        for name, q in (("start", start), ("goal", goal)):
            q = np.asarray(q, dtype=float)
            x = self.reduce(q) if q.shape == (29,) else q
            if x.shape != (self.dim,) or not np.all(np.isfinite(x)):
                raise ValueError(f"the {name} must be a posture (29,) or ({self.dim},) "
                                 f"values of {self.preset} joints, finite; got {q.shape}")
            if np.any(x < self.lower - 1e-9) or np.any(x > self.upper + 1e-9):
                bad = self.names[int(np.argmax((x < self.lower) | (x > self.upper)))]
                raise ValueError(f"the {name} has joint {bad} outside its limits")
            # a validity with an exact verdict (hybrid) uses it: never refuse a query
            # that the meshes call free
            if not getattr(validity, "valid_exact", validity.valid)(x):
                raise ValueError(f"the {name} posture is in collision for the "
                                 f"{validity.name} checker ({validity.describe(x)}); "
                                 "choose another, or lower the checker's margin")
            out.append(x)
        return out[0], out[1]
