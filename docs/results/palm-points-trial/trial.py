"""One-off trial: the paper geometry's arm networks on points of the hand mesh's
bounding box ("exact", what shipped before) against points of the palm box ("paper"),
with the same 57 named pairs (or all 169 point and 9 segment pairs: "all"), data,
split and budget; one torch thread.

    python docs/results/palm-points-trial/trial.py K exact|paper N_TRAIN MINUTES [all]

Trains 64-32-16 on N_TRAIN records of data/train-paper/smKK (30k held back as the
test part), scores the test part and the committed rejection-sampled set, and writes
smKK-GEOMETRY-N_TRAIN-MINUTES[-all].json beside this file.
"""
import json
import os
import sys
import time

import numpy as np
import torch

from sca_gym.dataset import load_dataset
from sca_gym.learning.metrics import confusion
from sca_gym.learning.points_network import PointsNetwork
from sca_gym.learning.train import TrainConfig, train_network
from sca_gym.link_points import PointDistances
from sca_gym.robot import ICub

torch.set_num_threads(1)
k, geometry, n_train, minutes = int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
allpairs = len(sys.argv) > 5 and sys.argv[5] == "all"
r = json.load(open("models/icub_v2_5/recipe-paper.json"))
names = r["sets"]["nn-paper"]["point_pairs_of"][str(k)]
data = load_dataset(f"data/train-paper/sm{k:02d}")
held = load_dataset(f"models/icub_v2_5/testsets-paper/sm{k:02d}-rejection.npz")
robot = ICub()
rng = np.random.default_rng(0)
order = rng.permutation(len(data.features))
test, train = order[:30000], order[30000:30000 + n_train]
y = data.collided(0.001)
if allpairs:
    every_segment = [(i, j) for i in range(3) for j in range(3)]
    un = PointsNetwork.unscaled(k, robot, None, every_segment, geometry)
else:
    named = PointDistances.named(robot, k, names, geometry)
    un = PointsNetwork.unscaled(k, robot, named.pairs, named.segment_pairs, geometry)
t = time.time()
d = un.distances_of(data.features[np.concatenate([train, test])])
net = un.scaled_by(d[:len(train)])
xin = net.inputs_of(data.features[train], d[:len(train)])
cfg = TrainConfig(seed=0, hidden=(64, 32, 16), max_minutes=minutes)
net.network, info = train_network(xin, y[train], cfg)
test_acc = confusion(y[test], net.network.gamma(net.inputs_of(data.features[test], d[len(train):])))
held_acc = confusion(held.collided(0.001), net.gamma(held.features))
out = {"k": k, "geometry": geometry, "all": allpairs, "n_train": n_train, "minutes": minutes,
       "epochs": info.get("epochs"), "seconds": time.time() - t,
       "test": {m: test_acc[m] for m in ("accuracy", "TPR", "TNR")},
       "held_out": {m: held_acc[m] for m in ("accuracy", "TPR", "TNR")}}
print(json.dumps(out))
tag = f"sm{k:02d}-{geometry}-{n_train}-{minutes:g}{'-all' if allpairs else ''}"
json.dump(out, open(os.path.join(os.path.dirname(__file__), f"{tag}.json"), "w"), indent=1)
