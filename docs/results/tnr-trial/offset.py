"""One-off trial: what Table VI's TNR target (>= 0.99) costs the shipped nn-paper
networks. Each network's Gamma on its rejection-sampled held-out set (half of it
collided below 1 mm, as Table VI's test parts), the posture called free when Gamma > b
for offsets b >= 0 (b = 0 is the shipped decision): per submodel, the smallest b of the
grid at which TNR (collided called collided) reaches the target, and the accuracy and
TPR there; then the eight Table VI rows' means at b = 0 and at each row's own b.

    python docs/results/tnr-trial/offset.py [TARGET]

Prints and writes offset.json beside this file. The held-out sets pick the offsets
here, so this measures the trade, it does not calibrate one.
"""
import json
import os
import sys

import numpy as np

from sca_gym.dataset import load_dataset
from sca_gym.learning.metrics import confusion
from sca_gym.learning.model import load_model

target = float(sys.argv[1]) if len(sys.argv) > 1 else 0.99
offsets = np.round(np.arange(0.0, 8.0001, 0.05), 2)
rows = {}
for k in (1, 2, 3, 4, 7, 8, 9, 10):  # Table VI's eight (5 and 6 are mirrors)
    model = load_model("models/icub_v2_5/nn-paper", k)
    data = load_dataset(f"models/icub_v2_5/testsets-paper/sm{k:02d}-rejection.npz")
    gamma, collided = model.gamma(data.features), data.collided(model.margin)
    at = [confusion(collided, gamma - b) for b in offsets]
    i = next((j for j, m in enumerate(at) if m["TNR"] >= target), None)
    rows[k] = {"at_0": {c: at[0][c] for c in ("accuracy", "TPR", "TNR")},
               "offset": None if i is None else float(offsets[i]),
               "at_offset": None if i is None else {c: at[i][c]
                                                    for c in ("accuracy", "TPR", "TNR")}}
    r = rows[k]
    print(f"SM {k:2d}: b = 0: acc {r['at_0']['accuracy']:.4f} TPR {r['at_0']['TPR']:.4f} "
          f"TNR {r['at_0']['TNR']:.4f};  TNR >= {target}: "
          + ("not in the grid" if i is None else
             f"b = {r['offset']:.2f}: acc {r['at_offset']['accuracy']:.4f} "
             f"TPR {r['at_offset']['TPR']:.4f} TNR {r['at_offset']['TNR']:.4f}"))
means = {}
for key in ("at_0", "at_offset"):
    have = [r[key] for r in rows.values() if r[key] is not None]
    means[key] = {c: float(np.mean([h[c] for h in have])) for c in ("accuracy", "TPR", "TNR")}
    print(f"mean of eight, {key}: " + ", ".join(f"{c} {v:.4f}" for c, v in means[key].items()))
json.dump({"target_TNR": target, "rows": rows, "means": means},
          open(os.path.join(os.path.dirname(__file__), "offset.json"), "w"), indent=1)
