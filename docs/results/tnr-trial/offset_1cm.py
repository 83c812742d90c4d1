"""One-off trial: what the false-free target (collided called free <= 2 %) costs the
default 1 cm set's arm networks (5 and 6 through the mirror networks of 3 and 2), if
Gamma's zero moved to an offset b >= 0 (Gamma - b, as `TrainConfig.tnr` would). Per
submodel, on the committed held-out sets through `Boundary.load(margin="1cm")`: the
smallest b of the grid at which the collided set's false-free rate is at most TARGET,
and there the balanced and rejection-sampled accuracy and the share of the near
bucket (1-5 cm free, balanced set) called free; for 5 and 6 also at the offset of the
network they share. The held-out sets pick b, so this measures the trade, it does not
calibrate one.

    python docs/results/tnr-trial/offset_1cm.py [TARGET]

Prints and writes offset_1cm.json beside this file.
"""
import json
import os
import sys

import numpy as np

from sca_gym import Boundary
from sca_gym.learning.evaluate import _boundary_gamma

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


boundary = Boundary.load(margin="1cm")
rows = {}
for k in (1, 2, 3, 5, 6):  # 5 and 6 through the mirror networks of 3 and 2
    kinds = {kind: _boundary_gamma(boundary, k, f"{sets}/sm{k:02d}-{kind}.npz", None)
             for kind in ("collided", "balanced", "rejection")}
    gamma = {kind: v[0] for kind, v in kinds.items()}
    truth = {kind: v[1] for kind, v in kinds.items()}
    d = kinds["balanced"][2].distance
    near = (d >= boundary.margin) & (d < 0.05)
    first = next((b for b in offsets if scores(gamma, truth, near, b)["false_free"] <= target),
                 None)
    rows[k] = {"network_of": boundary.sources[k], "at_0": scores(gamma, truth, near, 0.0),
               "offset": None if first is None else float(first),
               "at_offset": None if first is None else scores(gamma, truth, near, first)}
    partner = {5: 3, 6: 2}.get(k)
    if partner is not None:  # the offset its partner's network takes
        rows[k]["at_partner_offset"] = scores(gamma, truth, near, rows[partner]["offset"])
    for key in ("at_0", "at_offset", "at_partner_offset"):
        if rows[k].get(key) is not None:
            label = {"at_0": "b = 0", "at_offset": f"b = {first}",
                     "at_partner_offset": f"b of {partner}"}[key]
            print(f"SM {k} {label}: "
                  + json.dumps({c: round(v, 4) for c, v in rows[k][key].items()}), flush=True)
json.dump({"target_false_free": target, "rows": rows},
          open(os.path.join(os.path.dirname(__file__), "offset_1cm.json"), "w"), indent=1)
