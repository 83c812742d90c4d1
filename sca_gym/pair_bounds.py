"""Certified distance tables for link pairs that only two joints move relative to each
other (hip_1 vs upper_leg: hip roll and yaw; shoulder_1 vs upper_arm: shoulder roll and
yaw). Such pairs sit 1-5 cm apart in almost every posture, so without help every
whole-body label pays for their exact mesh distances.

For such a pair the distance is a function ``d(theta)`` of those joints alone. It is
computed exactly (mesh distance) at the centres of a grid over their whole range; away
from a node it cannot change faster than the child link's points move,

.. math::

    |d(\\theta) - d(\\theta')| \\le \\sum_j r_j |\\theta_j - \\theta'_j|,

where ``r_j`` bounds the distance of any child-mesh vertex from joint j's origin (hence
from its axis): the farthest vertex from the child-side joint plus the rigid offsets
between the joint origins, by the triangle inequality, so it holds in every posture.
At a posture, the node of its cell gives the certified range

    d_node - sum_j r_j |theta_j - node_j|  <=  d(theta)  <=  d_node + (same),

which decides the pair's label (collided / near / free) whenever the range does not
straddle a threshold; :class:`~sca_gym.MeshChecker` then skips its exact distance for
labels. The tables are data: ``sca-gym certify-pairs`` writes
``models/<robot>/pair_bounds.npz`` (with the robot's model hash) and a readable summary
``pair_bounds.json``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from .collision_pairs import load_pairs, model_dir
from .io import read_npz, write_json, write_npz
from .labels import NEAR
from .provenance import code_version
from .robot import ICub
from .scene import CollisionScene

TABLES_FILE = "pair_bounds.npz"
SUMMARY_FILE = "pair_bounds.json"
MAX_JOINTS = 2  #: pairs moved by more joints are not tabulated (the grid grows as h^-n)


def chain_joints(robot: ICub, parent: str, child: str) -> list[str] | None:
    """Controlled joints between two links when ``parent`` is an ancestor of ``child``
    (child side first), else None."""
    model = robot.fixed.model
    top = model.frames[model.getFrameId(parent)].parentJoint
    j = model.frames[model.getFrameId(child)].parentJoint
    path = []
    while j not in (0, top):
        path.append(model.names[j])
        j = model.parents[j]
    if j != top:
        return None
    return path if all(name in robot.joint_names for name in path) else None


def joint_radii(robot: ICub, scene: CollisionScene, child: str, joints: list[str]
                ) -> np.ndarray:
    """``r_j`` per joint (child side first): a posture-independent bound of the distance
    of the child's vertices from each joint's origin."""
    q = robot.zero()
    origins = robot.fixed.link_poses(q, joints)[:, :3, 3]  # Pinocchio's joint frames
    scene.set_posture(q)
    i = scene.index[child]
    vertices = scene._vertices[i] @ scene.poses[i, :3, :3].T + scene.poses[i, :3, 3]
    reach = float(np.max(np.linalg.norm(vertices - origins[0], axis=1)))
    offsets = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(origins, axis=0),
                                                              axis=1))])
    return reach + offsets


@dataclass
class PairTable:
    """Exact distances of one pair at the cell centres of a grid over its joints."""

    pair: tuple[str, str]
    joints: tuple[str, ...]
    index: np.ndarray     # (n,) the joints' indices in the 29-joint posture
    lower: np.ndarray     # (n,) grid start per joint (rad)
    step: np.ndarray      # (n,) cell width per joint (rad)
    radii: np.ndarray     # (n,) r_j (m)
    distance: np.ndarray  # grid of exact distances at the cell centres (m)

    def __post_init__(self) -> None:
        # plain floats for bounds(): a handful of numpy calls on 2-vectors cost more
        self._axes = [(int(i), float(lo), float(h), float(r), n) for i, lo, h, r, n in zip(
            self.index, self.lower, self.step, self.radii, self.distance.shape, strict=True)]

    def bounds(self, q: np.ndarray) -> tuple[float, float]:
        """Certified ``(lower, upper)`` of the pair's distance at posture ``q`` (29,)."""
        cell, slack = [], 0.0
        for i, lo, h, r, n in self._axes:
            theta = float(q[i])
            c = min(max(int((theta - lo) // h), 0), n - 1)
            cell.append(c)
            slack += r * abs(theta - (lo + (c + 0.5) * h))
        d = float(self.distance[tuple(cell)])
        return max(d - slack, 0.0), d + slack


def tabulate_pair(robot: ICub, scene: CollisionScene, parent: str, child: str,
                  step: float = 0.01, progress: bool = False) -> PairTable | None:
    """The table of one pair (see the module docs), or None when no joint, a branch, or
    more than :data:`MAX_JOINTS` joints separate the links."""
    joints = chain_joints(robot, parent, child)
    if not joints or len(joints) > MAX_JOINTS:
        return None
    index = np.array([robot.joint_names.index(j) for j in joints])
    span = robot.upper[index] - robot.lower[index]
    counts = np.maximum(1, np.ceil(span / step)).astype(int)
    steps = span / counts
    axes = [robot.lower[k] + h * (np.arange(n) + 0.5)
            for k, h, n in zip(index, steps, counts, strict=True)]
    nodes = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    q = robot.zero()
    ia, ib = scene.index[parent], scene.index[child]
    d = np.empty(len(nodes))
    for n, node in enumerate(tqdm(nodes, desc=f"{parent} - {child}", unit="node",
                                  disable=not progress, leave=False)):
        q[index] = node
        scene.set_posture(q)
        d[n] = scene.mesh_distance(ia, ib)
    return PairTable((parent, child), tuple(joints), index, robot.lower[index].copy(),
                     steps, joint_radii(robot, scene, child, joints), d.reshape(counts))


def candidate_pairs(robot: ICub) -> list[tuple[str, str]]:
    """Checked pairs moved by one or two joints, as (parent, child)."""
    out = []
    for a, b in sorted({p for ps in load_pairs(robot).values() for p in ps}):
        for parent, child in ((a, b), (b, a)):
            joints = chain_joints(robot, parent, child)
            if joints and len(joints) <= MAX_JOINTS:
                out.append((parent, child))
                break
    return out


def near_share(robot: ICub, scene: CollisionScene, pairs: list[tuple[str, str]],
               samples: int = 100, seed: int = 0) -> dict[tuple[str, str], float]:
    """Share of uniform postures in which each pair is closer than the near threshold:
    the pairs whose exact distance labels keep paying for."""
    hits = dict.fromkeys(pairs, 0)
    for q in robot.sample(samples, seed):
        scene.set_posture(q)
        for a, b in pairs:
            hits[a, b] += scene.mesh_distance(scene.index[a], scene.index[b]) < NEAR
    return {p: n / samples for p, n in hits.items()}


def certify_pairs(robot: ICub, out_dir: str | None = None, step: float = 0.01,
                  min_near_share: float = 0.5, samples: int = 100,
                  progress: bool = True) -> dict:
    """Tabulate the checked pairs moved by at most two joints that are near (< 5 cm)
    in at least ``min_near_share`` of ``samples`` uniform postures; write the tables
    and the summary to ``out_dir`` (default: the robot's shipped model folder)."""
    scene = CollisionScene(robot)
    shares = near_share(robot, scene, candidate_pairs(robot), samples)
    tables = [tabulate_pair(robot, scene, parent, child, step, progress)
              for (parent, child), share in shares.items() if share >= min_near_share]
    out_dir = out_dir or model_dir(robot)
    arrays = {"model_hash": np.array(robot.model_hash)}
    for i, t in enumerate(tables):
        arrays[f"pair_{i}"] = np.array(t.pair + t.joints)
        for name in ("lower", "step", "radii", "distance"):
            arrays[f"{name}_{i}"] = getattr(t, name)
    write_npz(os.path.join(out_dir, TABLES_FILE), compressed=True, **arrays)
    summary = {"robot_model": robot.model_name, "model_hash": robot.model_hash,
               "step_rad": step, "min_near_share": min_near_share, "samples": samples,
               "near_share": {" - ".join(p): v for p, v in shares.items()},
               "code_version": code_version(), "pairs": [
                   {"pair": list(t.pair), "joints": list(t.joints),
                    "nodes": int(t.distance.size), "radii_m": t.radii.tolist(),
                    "max_slack_m": float(t.radii @ (t.step / 2)),
                    "min_m": float(t.distance.min()), "max_m": float(t.distance.max())}
                   for t in tables]}
    write_json(summary, os.path.join(out_dir, SUMMARY_FILE))
    return summary


def load_tables(robot: ICub, path: str | None = None) -> dict[tuple[str, str], PairTable]:
    """Tables by pair (both orders), from ``path`` or the shipped file; empty when there
    is none. A file for other URDF/mesh files is refused."""
    path = path or os.path.join(model_dir(robot), TABLES_FILE)
    if not os.path.exists(path):
        return {}
    arrays = read_npz(path)
    if str(arrays["model_hash"]) != robot.model_hash:
        raise ValueError(f"{path} was tabulated for other URDF/mesh files than the "
                         f"installed '{robot.model_name}'; regenerate it with "
                         "`sca-gym certify-pairs`")
    tables = {}
    for i in range(sum(k.startswith("pair_") for k in arrays)):
        names = [str(s) for s in arrays[f"pair_{i}"]]
        pair, joints = (names[0], names[1]), tuple(names[2:])
        t = PairTable(pair, joints, np.array([robot.joint_names.index(j) for j in joints]),
                      arrays[f"lower_{i}"], arrays[f"step_{i}"], arrays[f"radii_{i}"],
                      arrays[f"distance_{i}"])
        tables[pair] = tables[pair[::-1]] = t
    return tables
