"""Anchors: postures a dataset is drawn around instead of uniformly.

A network is judged where its user goes: the pick-up IK drives the arms down beside the
legs and rests them on the learned boundary, a region that uniform proposals, and so
the held-out sets and the training data, rarely reach. A dataset with anchors
(``DatasetConfig.around``) replaces the uniform proposals by an anchor plus Gaussian
noise, its scale log-uniform in ``DatasetConfig.spread`` (normalised units: a share of
each joint's range), reflected into the limits; the buckets, quotas and balancing
perturbations are the same as for a uniform dataset. So the labels still come from the
meshes, only the postures are drawn where the task goes.

The anchors are kept in the dataset folder (``anchors.npz``, the submodel's features in
[0, 1]), and the configuration holds their digest, so a dataset resumes, grows and
reproduces without the file it was made from.
"""

from __future__ import annotations

import hashlib
import os

import numpy as np

from ..io import read_npz, write_npz
from ..robot import ICub
from ..submodels import Submodel, submodel
from .config import DatasetConfig

ANCHORS = "anchors.npz"  #: the anchors' file in a dataset folder
_LIMIT_SLACK = 1e-6  # rad: solver tolerances leave joints a hair outside their limits


def anchor_features(robot: ICub, sm: Submodel, postures: np.ndarray) -> np.ndarray:
    """The submodel's normalised features (N, dim) float32 in [0, 1] of ``postures``
    (N, 29) in radians, in the robot's joint order (:attr:`ICub.joint_names`).

    Raises ValueError for another shape, non-finite values or joints outside their
    limits (beyond a 1e-6 rad solver tolerance, which is clipped)."""
    q = np.asarray(postures, dtype=np.float64)
    n_joints = len(robot.lower)
    if q.ndim != 2 or q.shape[1] != n_joints or len(q) == 0:
        raise ValueError(f"anchors must be postures of shape (N, {n_joints}) in radians, "
                         f"got shape {q.shape}")
    if not np.isfinite(q).all():
        bad = int(np.flatnonzero(~np.isfinite(q).all(axis=1))[0])
        raise ValueError(f"anchor {bad} holds NaN or infinite joint values")
    f = np.asarray(sm.features)
    lo, hi = robot.lower[f], robot.upper[f]
    x = q[:, f]
    out = (x < lo - _LIMIT_SLACK) | (x > hi + _LIMIT_SLACK)
    if out.any():
        row, col = (int(v[0]) for v in np.nonzero(out))
        raise ValueError(f"anchor {row}: joint {robot.joint_names[f[col]]} = "
                         f"{x[row, col]:.4f} rad is outside its limits [{lo[col]:.4f}, "
                         f"{hi[col]:.4f}]; clip the postures to the robot's limits")
    return np.clip((x - lo) / (hi - lo), 0.0, 1.0).astype(np.float32)


def digest(features: np.ndarray) -> str:
    """Short SHA-256 of anchor features (float32 bytes): the configuration's ``around``."""
    a = np.ascontiguousarray(features, dtype=np.float32)
    return hashlib.sha256(str(a.shape).encode() + a.tobytes()).hexdigest()[:16]


def save_anchors(folder: str, features: np.ndarray) -> None:
    """Write the anchors into a dataset folder, atomically."""
    write_npz(os.path.join(folder, ANCHORS), sync=True,
              features=np.asarray(features, dtype=np.float32))


def read_anchor_file(path: str, dim: int) -> np.ndarray:
    """The anchor features (N, dim) float32 of an anchors file: a dataset folder's
    ``anchors.npz`` (or a copy of one), for a submodel with ``dim`` features. A dataset
    drawn around them matches that folder's, digest for digest."""
    try:
        x = read_npz(path)["features"]
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{path} is not a readable anchors file ({exc}): it must be the "
                         f"{ANCHORS} of a dataset folder drawn around postures") from exc
    if x.dtype != np.float32 or x.ndim != 2 or len(x) == 0 or x.shape[1] != dim:
        raise ValueError(f"{path} holds anchors of shape {x.shape} ({x.dtype}); this "
                         f"submodel's are (N, {dim}) float32: use the anchors of a dataset "
                         f"of the same submodel")
    if not (np.isfinite(x).all() and x.min() >= 0.0 and x.max() <= 1.0):
        raise ValueError(f"{path}: anchor features must be finite and in [0, 1] (a share "
                         f"of each joint's range)")
    return x


def load_anchors(folder: str, expected: str, dim: int) -> np.ndarray:
    """The anchors of a dataset folder, checked against the configuration's digest."""
    path = os.path.join(folder, ANCHORS)
    if not os.path.exists(path):
        raise ValueError(f"{path} is missing: this dataset is drawn around anchors; rerun "
                         f"`sca-gym dataset` with --around and the same postures file")
    try:
        x = read_npz(path)["features"]
    except (ValueError, KeyError) as exc:
        raise ValueError(f"{path} is not a readable anchors file ({exc}); move it away and "
                         f"rerun `sca-gym dataset` with --around and the same postures "
                         f"file") from exc
    if x.dtype != np.float32 or x.ndim != 2 or x.shape[1] != dim or digest(x) != expected:
        raise ValueError(f"{path} holds other anchors than this dataset's configuration "
                         f"(digest {expected}); move it away and rerun with --around")
    return x


def folder_anchors(config: DatasetConfig, out: str, anchors: np.ndarray | None
                   ) -> np.ndarray | None:
    """The anchors a dataset folder is drawn around (None for uniform proposals): the
    folder's own, checked against the configuration's digest, or the given ones, which a
    folder without them keeps."""
    if config.around is None:
        if anchors is not None:
            raise ValueError("anchors given for a dataset of uniform proposals; set the "
                             "configuration's around to their digest")
        return None
    dim = submodel(config.submodel).dim
    if anchors is not None:
        anchors = np.asarray(anchors, dtype=np.float32)
        if anchors.ndim != 2 or anchors.shape[1] != dim or digest(anchors) != config.around:
            raise ValueError(f"the anchors given are not the configuration's ({config.around})")
        if not os.path.exists(os.path.join(out, ANCHORS)):
            save_anchors(out, anchors)
            return anchors
    return load_anchors(out, config.around, dim)
