"""One-off: do the arm boundaries (submodels 1 and 2) get easier to learn from points on
the links than from joint angles alone?

    python docs/results/fk-features-trial/trial.py N MINUTES HIDDEN VARIANTS [SUBMODEL]
    # e.g. 300000 10 50,30,10 joints,fk,points 1   or   600000 45 96,48,24 points 1

Trains a tanh network (HIDDEN) on the first N records of data/train/smKK per variant,
with the same training settings (seed 0, at most MINUTES), and scores it on the
committed held-out sets of the submodel (balanced, uniform, rejection, joint-limit):

* ``joints``: the submodel's joint features alone (as the shipped networks);
* ``fk`` (submodel 1): plus the world positions of five frames per arm, upper arm to
  hand, both hands' rotation matrices and the 25 distances between the left and right
  frames;
* ``points``: plus the 169 distances between 13 points on each of the two limbs: three
  frame origins (shoulder, elbow, wrist; hip, knee, ankle), the midpoints of the two
  long links, and the 8 corners of the distal link's mesh bounding box (hand, foot) in
  its frame.

Added features are min-max scaled to [0, 1] on the training records. Writes
trial-smKK-N-HIDDEN.json beside this file (variants trained earlier are kept).
"""
import json
import os
import sys
import time

import numpy as np

from sca_gym.batch_kinematics import BatchForwardKinematics
from sca_gym.dataset import load_dataset
from sca_gym.geometry import load_link_geometry
from sca_gym.learning.metrics import confusion
from sca_gym.learning.train import TrainConfig, train_network
from sca_gym.robot import ICub
from sca_gym.submodels import SUBMODELS

N = int(sys.argv[1])
MINUTES = float(sys.argv[2])
HIDDEN = tuple(int(v) for v in sys.argv[3].split(","))
VARIANTS = sys.argv[4].split(",")
K = int(sys.argv[5]) if len(sys.argv) > 5 else 1
HERE = os.path.dirname(os.path.abspath(__file__))
robot, sm = ICub(), SUBMODELS[K - 1]
#: per limb: the frames whose origins are points, the frame pairs whose midpoints are,
#: and the distal link whose bounding-box corners are
LIMBS = {
    "arm": (("upper_arm", "elbow_1", "wrist_1"), (("upper_arm", "elbow_1"),
                                                  ("forearm", "wrist_1")), "hand"),
    "leg": (("upper_leg", "lower_leg", "ankle_1"), (("upper_leg", "lower_leg"),
                                                    ("lower_leg", "ankle_1")), "foot"),
}
PAIRS = {1: (("l", "arm"), ("r", "arm")), 2: (("l", "arm"), ("l", "leg"))}
SIDE = ("upper_arm", "elbow_1", "forearm", "wrist_1", "hand")
LINKS = sorted({f"{side}_{n}" for side, limb in PAIRS[K] for n in (
    *LIMBS[limb][0], *(f for pair in LIMBS[limb][1] for f in pair), LIMBS[limb][2])}
    | ({f"l_{n}" for n in SIDE} | {f"r_{n}" for n in SIDE} if K == 1 else set()))
fk = BatchForwardKinematics(robot, LINKS)
lo, hi = robot.lower[sm.features], robot.upper[sm.features]
_GEO = load_link_geometry(robot)


def _postures(x: np.ndarray) -> np.ndarray:
    q = np.zeros((len(x), robot.n_joints))
    q[:, sm.features] = lo + x * (hi - lo)
    return q


def _corners(link: str) -> np.ndarray:
    v = _GEO[link].vertices
    a, b = v.min(0), v.max(0)
    return np.array([[x, y, z, 1.0] for x in (a[0], b[0]) for y in (a[1], b[1])
                     for z in (a[2], b[2])])


def _limb_points(poses: np.ndarray, side: str, limb: str) -> np.ndarray:
    """(n, 13, 3) points of one limb."""
    origins, mids, distal = LIMBS[limb]
    at = {name: LINKS.index(f"{side}_{name}") for name in (
        *origins, *(f for pair in mids for f in pair), distal)}
    p = [poses[:, at[name], :3, 3] for name in origins]
    p += [0.5 * (poses[:, at[a], :3, 3] + poses[:, at[b], :3, 3]) for a, b in mids]
    corners = np.einsum("nij,kj->nki", poses[:, at[distal]], _corners(f"{side}_{distal}"))
    return np.concatenate([np.stack(p, axis=1), corners[..., :3]], axis=1)


def point_features(x: np.ndarray) -> np.ndarray:
    out = []
    for start in range(0, len(x), 20_000):
        poses = fk.poses(_postures(x[start:start + 20_000]))
        a, b = (_limb_points(poses, side, limb) for side, limb in PAIRS[K])
        out.append(np.linalg.norm(a[:, :, None] - b[:, None], axis=-1).reshape(len(a), -1))
    return np.vstack(out)


def fk_features(x: np.ndarray) -> np.ndarray:
    out = []
    for start in range(0, len(x), 50_000):
        q = _postures(x[start:start + 50_000])
        poses = fk.poses(q)[:, [LINKS.index(f"{s}_{n}") for s in "lr" for n in SIDE]]
        p = poses[:, :, :3, 3]  # (n, 10, 3)
        rot = poses[:, [4, 9], :3, :3].reshape(len(q), -1)
        cross = np.linalg.norm(p[:, :5, None] - p[:, None, 5:], axis=-1).reshape(len(q), -1)
        out.append(np.hstack([p.reshape(len(q), -1), rot, cross]))
    return np.vstack(out)


data = load_dataset(f"data/train/sm{K:02d}")
x, collided = data.features[:N].astype(np.float64), data.collided(0.01)[:N]
_RANGES: dict = {}


def scaler(make):
    def scaled(v: np.ndarray) -> np.ndarray:
        if make not in _RANGES:
            extra = make(x)
            _RANGES[make] = (extra.min(0), extra.max(0))
        fmin, fmax = _RANGES[make]
        return np.hstack([v, np.clip((make(v) - fmin) / (fmax - fmin), -0.5, 1.5)])
    return scaled


tests = {kind: load_dataset(f"models/icub_v2_5/testsets/sm{K:02d}-{kind}.npz")
         for kind in ("balanced", "uniform", "rejection", "limits")}
report = {"submodel": K, "records": N, "max_minutes": MINUTES, "hidden": HIDDEN,
          "frames": LINKS, "variants": {}}
out = os.path.join(HERE, f"trial-sm{K:02d}-{N}-{'-'.join(map(str, HIDDEN))}.json")
if os.path.exists(out):  # variants trained earlier at this size and width are kept
    with open(out) as fh:
        report["variants"] = json.load(fh)["variants"]
for name, feats in (("joints", lambda v: v), ("fk", scaler(fk_features)),
                    ("points", scaler(point_features))):
    if name not in VARIANTS:
        continue
    t = time.time()
    cfg = TrainConfig(seed=0, hidden=HIDDEN, max_minutes=MINUTES)
    net, info = train_network(feats(x).astype(np.float32), collided, cfg)
    scores = {}
    for kind, d in tests.items():
        m = confusion(d.collided(0.01), net.gamma(feats(d.features.astype(np.float64)).astype(
            np.float32)))
        scores[kind] = {"accuracy": round(m["accuracy"], 4),
                        "false_free_rate": round(m["false_free_rate"], 4)}
    report["variants"][name] = {"inputs": int(feats(x[:1]).shape[1]),
                                "epochs": info.get("epochs"),
                                "val_accuracy": info.get("val_accuracy"),
                                "train_seconds": round(time.time() - t), **scores}
    print(name, report["variants"][name], flush=True)
    with open(out, "w") as fh:
        json.dump(report, fh, indent=1)
