"""One-off trial: is a Table VI split that ends low a plateau of its training or of its
data? Submodel K's split R of `sca-gym report` (same permutation and test part), its
50-30-10 trained from the report's seed R (which the report's run reproduces) and from
other seeds, one torch thread:

    python docs/results/plateau-trial/trial.py K R SEED ...

Prints and writes trial-smK-splitR.json beside this file: per seed, the best validation
accuracy, the epochs, the seconds, the training and test accuracy.
"""
import json
import os
import sys
import time

import numpy as np
import torch

from sca_gym.dataset import load_dataset
from sca_gym.learning.metrics import confusion
from sca_gym.learning.train import TrainConfig, train_network

torch.set_num_threads(1)
k, r, seeds = int(sys.argv[1]), int(sys.argv[2]), [int(s) for s in sys.argv[3:]]
data = load_dataset(f"data/train-paper/sm{k:02d}")
x, y = data.features, data.collided(0.001)
perm = np.random.default_rng(r).permutation(len(x))
train, test = perm[30000:], perm[:30000]
out = []
for seed in seeds:
    t = time.time()
    net, info = train_network(x[train], y[train], TrainConfig(seed=seed, max_minutes=8))
    row = {"seed": seed, "val_accuracy": info["val_accuracy"], "best_epoch": info["best_epoch"],
           "epochs": info.get("epochs"), "seconds": round(time.time() - t, 1),
           "train_accuracy": confusion(y[train], net.gamma(x[train]))["accuracy"],
           "test_accuracy": confusion(y[test], net.gamma(x[test]))["accuracy"]}
    print(json.dumps(row), flush=True)
    out.append(row)
path = os.path.join(os.path.dirname(__file__), f"trial-sm{k}-split{r}.json")
json.dump(out, open(path, "w"), indent=1)
