"""One-off: how few point distances, and how narrow a network, keep the accuracy that
points on the links bring to the arm boundaries (docs/accuracy-study.md)?

    python docs/results/points-inputs-trial/trial.py K N MINUTES HIDDEN SELECTION
    # e.g. 1 300000 10 50,30,10 all     then   1 300000 10 50,30,10 top32

Trains a tanh network (HIDDEN, seed 0, at most MINUTES) on the first N records of
data/train/smKK, on the submodel's joint features plus point distances
(sca_gym.link_points), min-max scaled on the training records:

* ``all``: the 169 distances; the ranking of the distances by the norm of their
  first-layer weight column (inputs on one scale) is saved with the result;
* ``topD``: the D first distances of the ranking of the ``all`` run of the same K, N
  and HIDDEN (run it first), or of RANK=HIDDEN when that environment variable names one.

Scores on the committed held-out sets of the submodel (balanced, uniform, rejection,
joint-limit), written into trial-smKK.json beside this file under "N/HIDDEN/SELECTION".
"""
import json
import os
import sys
import time

import numpy as np

from sca_gym.dataset import load_dataset
from sca_gym.dataset.sampler import submodel_postures
from sca_gym.learning.metrics import confusion
from sca_gym.learning.train import TrainConfig, train_network
from sca_gym.link_points import PointDistances
from sca_gym.robot import ICub
from sca_gym.submodels import submodel

K, N, MINUTES = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
HIDDEN = tuple(int(v) for v in sys.argv[4].split(","))
SELECTION = sys.argv[5]
HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, f"trial-sm{K:02d}.json")
robot, sm = ICub(), submodel(K)
report = json.load(open(OUT)) if os.path.exists(OUT) else {"submodel": K, "runs": {}}
points = PointDistances.of_submodel(robot, K)
if SELECTION != "all":
    rank_of = f"{N}/{os.environ.get('RANK', sys.argv[4].replace(',', '-'))}/all"
    ranking = report["runs"][rank_of]["ranking"]
    points = PointDistances(points.a, points.b, points.pairs[ranking[:int(SELECTION[3:])]])


def postures(x: np.ndarray) -> np.ndarray:
    return submodel_postures(robot, sm, x)


data = load_dataset(f"data/train/sm{K:02d}")
x, collided = data.features[:N].astype(np.float64), data.collided(0.01)[:N]
d = points.distances(robot, postures(x))
dmin, dmax = d.min(0), d.max(0)


def inputs(v: np.ndarray, dist: np.ndarray | None = None) -> np.ndarray:
    dist = points.distances(robot, postures(v)) if dist is None else dist
    return np.hstack([v, (dist - dmin) / (dmax - dmin)]).astype(np.float32)


t = time.time()
net, info = train_network(inputs(x, d), collided,
                          TrainConfig(seed=0, hidden=HIDDEN, max_minutes=MINUTES))
run = {"inputs": sm.dim + len(points.pairs), "distances": len(points.pairs),
       "epochs": info.get("epochs"), "train_seconds": round(time.time() - t)}
for kind in ("balanced", "uniform", "rejection", "limits"):
    test = load_dataset(f"models/icub_v2_5/testsets/sm{K:02d}-{kind}.npz")
    m = confusion(test.collided(0.01), net.gamma(inputs(test.features.astype(np.float64))))
    run[kind] = {"accuracy": round(m["accuracy"], 4),
                 "false_free_rate": round(m["false_free_rate"], 4)}
if SELECTION == "all":
    norms = np.linalg.norm(net.weights[0][:, sm.dim:], axis=0)
    run["ranking"] = [int(i) for i in np.argsort(-norms)]
    run["top"] = [points.names[i] for i in run["ranking"][:24]]
print(SELECTION, {k: v for k, v in run.items() if k not in ("ranking", "top")}, flush=True)
report = json.load(open(OUT)) if os.path.exists(OUT) else report  # a parallel run wrote
report["runs"][f"{N}/{'-'.join(map(str, HIDDEN))}/{SELECTION}"] = run
with open(OUT + ".tmp", "w") as fh:
    json.dump(report, fh, indent=1)
os.replace(OUT + ".tmp", OUT)
