"""One-off: does the arm-arm boundary (submodel 1) get easier to learn from the arms'
link positions than from joint angles alone?

    python docs/results/fk-features-trial/trial.py [N] [MINUTES]

Trains the paper's 50-30-10 network twice on the first N records (default 300k) of
data/train/sm01, with the same training settings: on the 14 joint features alone, and
on those plus forward-kinematics features (the world positions of five frames per arm,
upper arm to hand; both hands' rotation matrices; the 25 distances between the left and
right frames), each min-max scaled to [0, 1] on the training records. Scores both on the
committed held-out sets of submodel 1 (balanced, uniform, rejection, joint-limit).
Writes trial.json beside this file.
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
HERE = os.path.dirname(os.path.abspath(__file__))
robot, sm = ICub(), SUBMODELS[0]
SIDE = ("upper_arm", "elbow_1", "forearm", "wrist_1", "hand")
LINKS = [f"l_{n}" for n in SIDE] + [f"r_{n}" for n in SIDE]
fk = BatchForwardKinematics(robot, LINKS)
lo, hi = robot.lower[sm.features], robot.upper[sm.features]


def fk_features(x: np.ndarray) -> np.ndarray:
    out = []
    for start in range(0, len(x), 50_000):
        q = np.zeros((len(x[start:start + 50_000]), robot.n_joints))
        q[:, sm.features] = lo + x[start:start + 50_000] * (hi - lo)
        poses = fk.poses(q)
        p = poses[:, :, :3, 3]  # (n, 10, 3)
        rot = poses[:, [4, 9], :3, :3].reshape(len(q), -1)
        cross = np.linalg.norm(p[:, :5, None] - p[:, None, 5:], axis=-1).reshape(len(q), -1)
        out.append(np.hstack([p.reshape(len(q), -1), rot, cross]))
    return np.vstack(out)


data = load_dataset("data/train/sm01")
x, collided = data.features[:N].astype(np.float64), data.collided(0.01)[:N]
extra = fk_features(x)
fmin, fmax = extra.min(0), extra.max(0)


def scaled(x: np.ndarray) -> np.ndarray:
    return np.hstack([x, np.clip((fk_features(x) - fmin) / (fmax - fmin), -0.5, 1.5)])


tests = {kind: load_dataset(f"models/icub_v2_5/testsets/sm01-{kind}.npz")
         for kind in ("balanced", "uniform", "rejection", "limits")}
report = {"records": N, "max_minutes": MINUTES, "fk_frames": LINKS, "variants": {}}
for name, feats in (("joints", lambda v: v), ("joints + fk", scaled)):
    t = time.time()
    cfg = TrainConfig(seed=0, hidden=(50, 30, 10), max_minutes=MINUTES)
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
    with open(os.path.join(HERE, "trial.json"), "w") as fh:
        json.dump(report, fh, indent=1)
