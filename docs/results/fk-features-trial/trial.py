"""One-off: does the arm-arm boundary (submodel 1) get easier to learn from the arms'
link positions than from joint angles alone?

    python docs/results/fk-features-trial/trial.py [N] [MINUTES] [HIDDEN] [VARIANTS]
    # e.g. 300000 10 50,30,10 joints,fk   or   600000 25 96,48,24 fk

Trains the paper's 50-30-10 network twice on the first N records (default 300k) of
data/train/sm01, with the same training settings: on the 14 joint features alone, and
on those plus forward-kinematics features (the world positions of five frames per arm,
upper arm to hand; both hands' rotation matrices; the 25 distances between the left and
right frames), each min-max scaled to [0, 1] on the training records. Variant ``points``:
the joint features and the 169 distances between 13 points per arm (the shoulder,
elbow and wrist frame origins, the midpoints of upper arm and forearm, and the 8
corners of the hand mesh's bounding box in its frame), scaled the same way. Scores both on the
committed held-out sets of submodel 1 (balanced, uniform, rejection, joint-limit).
Writes trial-N-HIDDEN.json beside this file.
"""
import json
import os
import sys
import time

import numpy as np

from sca_gym.batch_kinematics import BatchForwardKinematics
from sca_gym.dataset import load_dataset
from sca_gym.learning.metrics import confusion
from sca_gym.learning.train import TrainConfig, train_network
from sca_gym.robot import ICub
from sca_gym.submodels import SUBMODELS

N = int(sys.argv[1]) if len(sys.argv) > 1 else 300_000
MINUTES = float(sys.argv[2]) if len(sys.argv) > 2 else 10.0
HIDDEN = tuple(int(v) for v in (sys.argv[3] if len(sys.argv) > 3 else "50,30,10").split(","))
VARIANTS = (sys.argv[4] if len(sys.argv) > 4 else "joints,fk").split(",")
HERE = os.path.dirname(os.path.abspath(__file__))
robot, sm = ICub(), SUBMODELS[0]
SIDE = ("upper_arm", "elbow_1", "forearm", "wrist_1", "hand")
LINKS = [f"l_{n}" for n in SIDE] + [f"r_{n}" for n in SIDE]
fk = BatchForwardKinematics(robot, LINKS)
lo, hi = robot.lower[sm.features], robot.upper[sm.features]


def _postures(x: np.ndarray) -> np.ndarray:
    q = np.zeros((len(x), robot.n_joints))
    q[:, sm.features] = lo + x * (hi - lo)
    return q


def point_features(x: np.ndarray) -> np.ndarray:
    from sca_gym.geometry import load_link_geometry

    geo = load_link_geometry(robot)
    out = []
    for start in range(0, len(x), 20_000):
        poses = fk.poses(_postures(x[start:start + 20_000]))
        sides = []
        for side, offset in (("l", 0), ("r", 5)):
            v = geo[f"{side}_hand"].vertices
            lo_, hi_ = v.min(0), v.max(0)
            corners = np.array([[a, b, c, 1.0] for a in (lo_[0], hi_[0])
                                for b in (lo_[1], hi_[1]) for c in (lo_[2], hi_[2])])
            p = poses[:, offset:offset + 5, :3, 3]  # upper arm, elbow, forearm, wrist, hand
            hand = np.einsum("nij,kj->nki", poses[:, offset + 4], corners)[..., :3]
            mids = 0.5 * (p[:, [0, 2]] + p[:, [1, 3]])
            sides.append(np.concatenate([p[:, [0, 1, 3]], mids, hand], axis=1))  # (n, 13, 3)
        left, right = sides
        out.append(np.linalg.norm(left[:, :, None] - right[:, None], axis=-1).reshape(
            len(left), -1))
    return np.vstack(out)


def fk_features(x: np.ndarray) -> np.ndarray:
    out = []
    for start in range(0, len(x), 50_000):
        q = _postures(x[start:start + 50_000])
        poses = fk.poses(q)
        p = poses[:, :, :3, 3]  # (n, 10, 3)
        rot = poses[:, [4, 9], :3, :3].reshape(len(q), -1)
        cross = np.linalg.norm(p[:, :5, None] - p[:, None, 5:], axis=-1).reshape(len(q), -1)
        out.append(np.hstack([p.reshape(len(q), -1), rot, cross]))
    return np.vstack(out)


data = load_dataset("data/train/sm01")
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


tests = {kind: load_dataset(f"models/icub_v2_5/testsets/sm01-{kind}.npz")
         for kind in ("balanced", "uniform", "rejection", "limits")}
report = {"records": N, "max_minutes": MINUTES, "hidden": HIDDEN, "fk_frames": LINKS,
          "variants": {}}
out = os.path.join(HERE, f"trial-{N}-{'-'.join(map(str, HIDDEN))}.json")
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
