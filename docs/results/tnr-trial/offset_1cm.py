"""One-off trial: what the false-free target (collided called free <= 2 %) costs the
default 1 cm set's arm networks, if Gamma's zero moved to an offset b >= 0 (Gamma - b,
as `TrainConfig.tnr` would). Per network, on the committed held-out sets: the
smallest b of the grid at which the collided set's false-free rate is at most TARGET,
and there the balanced and rejection-sampled accuracy and the share of the near
bucket (1-5 cm free, balanced set) called free. The held-out sets pick b, so this
measures the trade, it does not calibrate one.

    python docs/results/tnr-trial/offset_1cm.py [TARGET]

Prints and writes offset_1cm.json beside this file.
"""
import json
import os
import sys

import numpy as np

from sca_gym.dataset import load_dataset
from sca_gym.learning.model import load_model

target = float(sys.argv[1]) if len(sys.argv) > 1 else 0.02
offsets = np.round(np.arange(0.0, 10.0001, 0.05), 2)
sets = "models/icub_v2_5/testsets"
def scores(gamma: dict, truth: dict, near: np.ndarray, b: float) -> dict:
    """The figures with Gamma's zero at b (truth: each set's collided labels)."""
    free = {kind: g - b > 0 for kind, g in gamma.items()}
    return {"false_free": float(np.mean(free["collided"][truth["collided"]])),
            "balanced_accuracy": float(np.mean(free["balanced"] != truth["balanced"])),
            "rejection_accuracy": float(np.mean(free["rejection"] != truth["rejection"])),
            "near_called_free": float(np.mean(free["balanced"][near]))}


rows = {}
for k in (1, 2, 3):
    model = load_model("models/icub_v2_5/nn-1cm", k)
    kinds = {kind: load_dataset(f"{sets}/sm{k:02d}-{kind}.npz")
             for kind in ("collided", "balanced", "rejection")}
    gamma = {kind: model.gamma(d.features) for kind, d in kinds.items()}
    truth = {kind: d.collided(model.margin) for kind, d in kinds.items()}
    d = kinds["balanced"].distance
    near = (d >= model.margin) & (d < 0.05)
    first = next((b for b in offsets if scores(gamma, truth, near, b)["false_free"] <= target),
                 None)
    rows[k] = {"at_0": scores(gamma, truth, near, 0.0),
               "offset": None if first is None else float(first),
               "at_offset": None if first is None else scores(gamma, truth, near, first)}
    print(f"SM {k}: b = 0: {json.dumps({c: round(v, 4) for c, v in rows[k]['at_0'].items()})}"
          f"\n      b = {first}: "
          + json.dumps({c: round(v, 4) for c, v in (rows[k]["at_offset"] or {}).items()}),
          flush=True)
json.dump({"target_false_free": target, "rows": rows},
          open(os.path.join(os.path.dirname(__file__), "offset_1cm.json"), "w"), indent=1)
