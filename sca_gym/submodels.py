"""The paper's ten submodels (Table I) as data.

Each submodel varies a subset of the 29 joints (its *features*, in the order of
:data:`sca_gym.joints.JOINT_NAMES`) and checks the link pairs between two link groups,
plus, for the limb-versus-trunk submodels, the non-adjacent pairs inside the limb (hand
against upper arm, foot against thigh), as the authors did. Which pairs are actually
checked is derived from the URDF by :mod:`sca_gym.collision_pairs` and committed in
``models/<robot>/collision_pairs.json``.

Mirrored submodels (5, 6, 7, 10) reuse the networks of their partners (3, 2, 4, 9):
``x_partner = M(x)``, where ``M`` swaps left and right limb features (which, in this
joint order, keeps feature positions) and maps the torso roll and yaw features
``x -> 1 - x`` (their limits are symmetric). Gradient entries of the flipped features
change sign.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .joints import JOINT_GROUPS, JOINT_NAMES, MIRROR_FLIPPED, mirror_name

#: Collision links of the iCub v2 family, grouped by body part.
LINK_GROUPS: dict[str, tuple[str, ...]] = {
    "torso_head": ("root_link", "torso_1", "torso_2", "chest", "neck_1", "neck_2", "head"),
    "left_arm": ("l_shoulder_1", "l_shoulder_2", "l_shoulder_3", "l_upper_arm",
                 "l_elbow_1", "l_forearm", "l_wrist_1", "l_hand"),
    "right_arm": ("r_shoulder_1", "r_shoulder_2", "r_shoulder_3", "r_upper_arm",
                  "r_elbow_1", "r_forearm", "r_wrist_1", "r_hand"),
    "left_leg": ("l_hip_1", "l_hip_2", "l_hip_3", "l_upper_leg", "l_lower_leg",
                 "l_ankle_1", "l_ankle_2", "l_foot"),
    "right_leg": ("r_hip_1", "r_hip_2", "r_hip_3", "r_upper_leg", "r_lower_leg",
                  "r_ankle_1", "r_ankle_2", "r_foot"),
}

# Table I: number, varied joint groups, the two checked link groups, the limb whose
# internal pairs are checked too, and the mirror partner whose network is reused.
TABLE_I: tuple[tuple[int, tuple[str, ...], tuple[str, str], str | None, int | None], ...] = (
    (1, ("left_arm", "right_arm"), ("left_arm", "right_arm"), None, None),
    (2, ("torso", "left_leg", "left_arm"), ("left_arm", "left_leg"), None, None),
    (3, ("torso", "right_leg", "left_arm"), ("left_arm", "right_leg"), None, None),
    (4, ("torso", "left_arm"), ("left_arm", "torso_head"), "left_arm", None),
    (5, ("torso", "left_leg", "right_arm"), ("right_arm", "left_leg"), None, 3),
    (6, ("torso", "right_leg", "right_arm"), ("right_arm", "right_leg"), None, 2),
    (7, ("torso", "right_arm"), ("right_arm", "torso_head"), "right_arm", 4),
    (8, ("left_leg", "right_leg"), ("left_leg", "right_leg"), None, None),
    (9, ("torso", "left_leg"), ("left_leg", "torso_head"), "left_leg", None),
    (10, ("torso", "right_leg"), ("right_leg", "torso_head"), "right_leg", 9),
)


@dataclass(frozen=True)
class Submodel:
    """One row of Table I.

    Attributes:
        number: 1..10 as in the paper.
        joints: varied joints, in feature order (ascending in ``JOINT_NAMES``).
        link_groups: the two groups of :data:`LINK_GROUPS` checked against each other.
        limb: group whose internal (non-adjacent) pairs are checked too, or None.
        mirror_of: number of the submodel whose network this one reuses, or None.
    """

    number: int
    joints: tuple[str, ...]
    link_groups: tuple[str, str]
    limb: str | None = None
    mirror_of: int | None = None

    @property
    def dim(self) -> int:
        """Number of features."""
        return len(self.joints)

    @cached_property
    def features(self) -> np.ndarray:
        """Indices of the features in the 29-joint posture vector."""
        return np.array([JOINT_NAMES.index(j) for j in self.joints], dtype=int)

    @property
    def learned(self) -> bool:
        """True for the six submodels with a network of their own."""
        return self.mirror_of is None

    @property
    def links(self) -> tuple[str, ...]:
        """All links this submodel may check."""
        return tuple(dict.fromkeys(
            link for group in self.link_groups for link in LINK_GROUPS[group]))

    def candidate_pairs(self) -> list[tuple[str, str]]:
        """Every link pair this submodel could check, before any exclusion."""
        group_a, group_b = (LINK_GROUPS[g] for g in self.link_groups)
        pairs = [(a, b) for a in group_a for b in group_b]
        if self.limb is not None:
            limb = LINK_GROUPS[self.limb]
            pairs += [(a, b) for i, a in enumerate(limb) for b in limb[i + 1:]]
        return pairs

    def description(self) -> str:
        groups = " vs ".join(g.replace("_", " ") for g in self.link_groups)
        if self.limb:
            groups += f" (+ within {self.limb.replace('_', ' ')})"
        return groups

    @cached_property
    def mirror_map(self) -> tuple[np.ndarray, np.ndarray]:
        """``(perm, flip)`` such that the partner's features are
        ``x_p = where(flip, 1 - x[perm], x[perm])``; identity for learned submodels."""
        if self.mirror_of is None:
            return np.arange(self.dim), np.zeros(self.dim, dtype=bool)
        partner = submodel(self.mirror_of)
        # feature i of the partner is the mirror image of our joint mirror_name(joint_i)
        perm = np.array([self.joints.index(mirror_name(j)) for j in partner.joints])
        flip = np.array([j in MIRROR_FLIPPED for j in partner.joints])
        return perm, flip


def _build() -> tuple[Submodel, ...]:
    out = []
    for number, joint_groups, link_groups, limb, mirror_of in TABLE_I:
        wanted = {j for g in joint_groups for j in JOINT_GROUPS[g]}
        joints = tuple(j for j in JOINT_NAMES if j in wanted)
        out.append(Submodel(number, joints, link_groups, limb, mirror_of))
    return tuple(out)


#: The ten submodels, ``SUBMODELS[k - 1].number == k``.
SUBMODELS: tuple[Submodel, ...] = _build()


def submodel(number: int) -> Submodel:
    """The submodel with this number (1..10); ValueError otherwise."""
    if (isinstance(number, bool | np.bool_) or not isinstance(number, int | np.integer)
            or not 1 <= number <= len(SUBMODELS)):
        raise ValueError(f"unknown submodel {number!r}; submodels are numbered 1 to "
                         f"{len(SUBMODELS)} (paper Table I)")
    return SUBMODELS[int(number) - 1]
