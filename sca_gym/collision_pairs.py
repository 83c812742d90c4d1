"""Derive the link pairs each submodel checks, from the URDF, as MoveIt's setup
assistant does, and keep them in a reviewable JSON file.

A candidate pair of a submodel (:meth:`Submodel.candidate_pairs`) is excluded when

* **adjacent**: the two links belong to the same rigid body or to a parent and a child
  body, after merging links joined by fixed joints (``r_hip_2`` + ``r_hip_3``,
  ``r_shoulder_3`` + ``r_upper_arm``, ``r_ankle_2`` + ``r_foot``); or
* **always close**: its meshes are closer than the collided threshold (1 cm) in at
  least ``always`` (default 95 %) of postures sampled uniformly within the joint limits
  (all 29 joints varied), as MoveIt's "always in collision"; or
* **joint overlap**: the two links are at most ``overlap_joints`` (3) moving joints
  apart on one kinematic chain (around a 3-DoF shoulder, hip or wrist) and closer than
  1 cm in at least ``overlap`` (30 %) of the sampled postures. On iCubGazeboV2_5 this
  catches root_link against the upper leg and hip (close in 40-70 % of postures) whose
  meshes interpenetrate around the hip joints; the authors excluded the same
  root/torso-hip pairs on their model. The measured fractions of kept pairs stay far
  below (see the ``close_fraction`` of each checked pair in the file); or
* **constant distance**: the distance is the same (within 0.1 mm) in every one of the
  first ``constant_samples`` postures and above the collided threshold: the two links
  only turn about a common axis (``l_hip_1`` and ``r_hip_1``, both on the hip pitch
  axis, 1.43 cm apart), so they can never collide and their distance says nothing
  about the posture.

The sampled postures are closed under the left/right mirror, so that a mirror-symmetric
robot gets mirror-symmetric pair lists. Regenerate with ``sca-gym pairs``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from importlib import resources

import numpy as np

from .labels import COLLIDED, NEAR
from .robot import ICub
from .scene import CollisionScene
from .submodels import SUBMODELS

PAIRS_FILE = "collision_pairs.json"
MODEL_DIRS = {"iCubGazeboV2_5": "icub_v2_5"}


def model_dir(robot: ICub) -> str:
    """Folder of the shipped data for ``robot`` (``sca_gym/models/<name>``)."""
    if robot.model_name not in MODEL_DIRS:
        raise ValueError(f"no shipped data for iCub model '{robot.model_name}'; shipped: "
                         f"{sorted(MODEL_DIRS)}. Run `sca-gym pairs --out FILE` to "
                         "derive the collision pairs for this model")
    return str(resources.files("sca_gym.models") / MODEL_DIRS[robot.model_name])


def rigid_bodies(robot: ICub) -> dict[str, str]:
    """Map every URDF link to the root link of its rigid body (fixed joints merged)."""
    parent_of = {j.child: (j.parent, j.kind) for j in robot.urdf_joints}
    body = {}
    for link in {*parent_of, *(j.parent for j in robot.urdf_joints)}:
        top = link
        while top in parent_of and parent_of[top][1] == "fixed":
            top = parent_of[top][0]
        body[link] = top
    return body


def adjacency(robot: ICub) -> Callable[[str, str], str | None]:
    """A function telling why two links are adjacent (a reason string) or None."""
    body = rigid_bodies(robot)
    moving = {(body[j.parent], body[j.child]): j.name
              for j in robot.urdf_joints if j.kind != "fixed"}

    def why(a: str, b: str) -> str | None:
        ba, bb = body[a], body[b]
        if ba == bb:
            return f"adjacent: same rigid body '{ba}' (fixed joints)"
        joint = moving.get((ba, bb)) or moving.get((bb, ba))
        if joint:
            return f"adjacent: parent/child through joint '{joint}'"
        return None

    return why


def joints_between(robot: ICub) -> Callable[[str, str], int | None]:
    """Number of moving joints on the kinematic path between two links when one is an
    ancestor of the other, else None (different limbs)."""
    parent_of = {j.child: (j.parent, j.kind) for j in robot.urdf_joints}

    def chain(link: str) -> list[tuple[str, int]]:
        out, moving = [(link, 0)], 0
        while link in parent_of:
            link, kind = parent_of[link]
            moving += kind != "fixed"
            out.append((link, moving))
        return out

    def count(a: str, b: str) -> int | None:
        for top, bottom in ((a, b), (b, a)):
            for link, moving in chain(bottom):
                if link == top:
                    return moving
        return None

    return count


def derive_pairs(robot: ICub, samples: int = 2000, seed: int = 0, always: float = 0.95,
                 overlap: float = 0.30, overlap_joints: int = 3, constant_samples: int = 64,
                 threshold: float = COLLIDED, progress: bool = False) -> dict:
    """Derive checked and excluded pairs of every submodel; returns the JSON report."""
    why_adjacent = adjacency(robot)
    n_joints = joints_between(robot)
    scene = CollisionScene(robot)
    candidates = {}
    for sm in SUBMODELS:
        for a, b in sm.candidate_pairs():
            candidates.setdefault((a, b), why_adjacent(a, b))
    tested = [p for p, reason in candidates.items() if reason is None]
    ia = np.array([scene.index[a] for a, _ in tested])
    ib = np.array([scene.index[b] for _, b in tested])

    rng = np.random.default_rng(seed)
    half = robot.sample((samples + 1) // 2, rng)
    postures = np.vstack([half, robot.mirror(half)])[:samples]
    close = np.zeros(len(tested), dtype=np.int64)
    # distance range of each pair over the first postures (inf where provably far)
    d_min = np.full(len(tested), np.inf)
    d_max = np.zeros(len(tested))
    for q in postures[:constant_samples]:
        scene.set_posture(q)
        bounds = scene.lower_bounds(ia, ib)
        for k in range(len(tested)):
            d = (scene.mesh_distance(int(ia[k]), int(ib[k])) if bounds[k] < NEAR
                 else np.inf)
            d_min[k], d_max[k] = min(d_min[k], d), max(d_max[k], d)
    with np.errstate(invalid="ignore"):  # inf - inf for pairs that stayed far apart
        spread = d_max - d_min
    constant = dict(zip(tested, (spread < 1e-4) & (d_min >= threshold), strict=True))
    constant_d = dict(zip(tested, d_min, strict=True))
    iterator = postures
    if progress:
        from tqdm import tqdm
        iterator = tqdm(postures, desc="sampling postures", unit="posture")
    for q in iterator:
        scene.set_posture(q)
        for k in np.flatnonzero(scene.lower_bounds(ia, ib) < threshold):
            a, b = int(ia[k]), int(ib[k])
            if scene.hull_distance(a, b) < threshold and scene.mesh_distance(a, b) < threshold:
                close[k] += 1
    fraction = dict(zip(tested, close / len(postures), strict=True))

    report = {
        "robot_model": robot.model_name,
        "model_hash": robot.model_hash,
        "generated_by": f"sca-gym pairs --samples {samples} --seed {seed} --always {always} "
                        f"--overlap {overlap}",
        "criteria": {
            "adjacent": "same rigid body after merging fixed joints, or parent/child bodies",
            "always_close": {"threshold_m": threshold, "min_fraction": always,
                             "samples": len(postures), "sampling": "uniform within joint "
                             "limits over all 29 joints, closed under the mirror"},
            "joint_overlap": {"threshold_m": threshold, "min_fraction": overlap,
                              "max_joints_apart": overlap_joints},
            "constant_distance": {"tolerance_m": 1e-4, "samples": constant_samples},
        },
        "submodels": {},
    }
    for sm in SUBMODELS:
        checked, excluded = [], []
        for a, b in sm.candidate_pairs():
            reason = candidates[(a, b)]
            share = (f"within {threshold * 100:g} cm in {fraction.get((a, b), 0) * 100:.1f} % "
                     f"of {len(postures)} postures")
            apart = n_joints(a, b)
            if reason is None and fraction[(a, b)] >= always:
                reason = f"always close: {share}"
            elif (reason is None and fraction[(a, b)] >= overlap and apart is not None
                  and apart <= overlap_joints):
                reason = f"joint overlap: {apart} joints apart on one chain, {share}"
            elif reason is None and constant[(a, b)]:
                reason = (f"constant distance: {constant_d[(a, b)] * 100:.2f} cm in all "
                          f"{constant_samples} postures checked")
            if reason is None:
                checked.append({"pair": [a, b], "close_fraction": round(fraction[(a, b)], 4)})
            else:
                excluded.append({"pair": [a, b], "reason": reason})
        report["submodels"][str(sm.number)] = {
            "links": sm.description(), "checked": checked, "excluded": excluded}
    return report


def load_pairs(robot: ICub, path: str | None = None) -> dict[int, tuple[tuple[str, str], ...]]:
    """Checked pairs per submodel number, from ``path`` or the shipped file.

    Raises:
        ValueError: the file was derived for another robot model or other meshes.
    """
    path = path or os.path.join(model_dir(robot), PAIRS_FILE)
    try:
        with open(path) as fh:
            report = json.load(fh)
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read collision pairs from {path}: {exc}; regenerate "
                         "them with `sca-gym pairs`") from exc
    if report.get("robot_model") != robot.model_name:
        raise ValueError(f"{path} holds pairs for robot model '{report.get('robot_model')}',"
                         f" not '{robot.model_name}'")
    if report.get("model_hash") != robot.model_hash:
        raise ValueError(f"{path} was derived from other URDF/mesh files than the installed "
                         f"'{robot.model_name}' (hash mismatch); regenerate with "
                         "`sca-gym pairs`")
    return {int(k): tuple((p["pair"][0], p["pair"][1]) for p in v["checked"])
            for k, v in report["submodels"].items()}
