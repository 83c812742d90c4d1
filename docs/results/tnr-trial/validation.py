"""One-off trial: the shipped nn-paper networks with Gamma's zero moved as
`TrainConfig.tnr` would move it (sca_gym.learning.calibration), without training
again: each network's validation rows are those of its training (seed 0, the first 10 %
of the permutation of its dataset's records), the offset b the smallest at which their
collided records reach the target TNR, then judged on the rejection-sampled held-out
sets, which no offset saw.

    python docs/results/tnr-trial/validation.py [TARGET]

Prints and writes validation.json beside this file.
"""
import json
import os
import sys

import numpy as np

from sca_gym.dataset import load_dataset
from sca_gym.learning.calibration import tnr_offset
from sca_gym.learning.metrics import confusion
from sca_gym.learning.model import load_model
from sca_gym.learning.train import TrainConfig, _split

target = float(sys.argv[1]) if len(sys.argv) > 1 else 0.99
keys = ("accuracy", "TPR", "TNR")
rows = {}
for k in (1, 2, 3, 4, 7, 8, 9, 10):  # Table VI's eight (5 and 6 are mirrors)
    model = load_model("models/icub_v2_5/nn-paper", k)
    config = TrainConfig(**{**model.card["training"]["config"],
                            "hidden": tuple(model.card["training"]["config"]["hidden"])})
    held = load_dataset(f"models/icub_v2_5/testsets-paper/sm{k:02d}-rejection.npz")
    g, y = model.gamma(held.features), held.collided(model.margin)
    path = f"data/train-paper/sm{k:02d}"
    if not os.path.exists(path):  # (not drawn on this machine: not calibrated, b = 0)
        rows[k] = {"offset": None, "rejection": {w: {c: confusion(y, g)[c] for c in keys}
                                                 for w in ("before", "after")}}
        print(f"SM {k:2d}: no {path}: not calibrated; rejection set TNR "
              f"{rows[k]['rejection']['before']['TNR']:.4f}", flush=True)
        continue
    train = load_dataset(path)
    val = _split(len(train.features), config)[0]
    g_val, y_val = model.gamma(train.features[val]), train.collided(model.margin)[val]
    b = tnr_offset(g_val[y_val], target)
    rows[k] = {"offset": b,
               "validation": {"before": {c: confusion(y_val, g_val)[c] for c in keys},
                              "after": {c: confusion(y_val, g_val - b)[c] for c in keys}},
               "rejection": {"before": {c: confusion(y, g)[c] for c in keys},
                             "after": {c: confusion(y, g - np.nextafter(b, np.inf))[c]
                                       for c in keys}}}
    r = rows[k]["rejection"]
    print(f"SM {k:2d}: b = {b:.3f}; rejection set acc {r['before']['accuracy']:.4f} -> "
          f"{r['after']['accuracy']:.4f}, TPR {r['before']['TPR']:.4f} -> "
          f"{r['after']['TPR']:.4f}, TNR {r['before']['TNR']:.4f} -> {r['after']['TNR']:.4f}"
          f" (validation TNR {rows[k]['validation']['before']['TNR']:.4f} -> "
          f"{rows[k]['validation']['after']['TNR']:.4f})", flush=True)
means = {f"rejection_{w}": {c: float(np.mean([rows[k]["rejection"][w][c] for k in rows]))
                            for c in keys} for w in ("before", "after")}
for name, m in means.items():
    print(f"mean of eight, {name} (b = 0 where not calibrated): "
          + ", ".join(f"{c} {v:.4f}" for c, v in m.items()))
json.dump({"target_TNR": target, "rows": rows, "means": means},
          open(os.path.join(os.path.dirname(__file__), "validation.json"), "w"), indent=1)
