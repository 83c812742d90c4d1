"""One-off: where the shipped 1 cm network of a submodel errs on its committed held-out sets.

    python docs/results/hand-points-trial/errors.py K [FOLDER]

Per set: the false-free (collided called free) and false-collided counts at Gamma = 0,
the closest link pairs of the errors by the exact meshes (the sets' ``pair`` column),
the errors' distance quantiles, and the share of the set within 1, 2, 3, 5 mm of 1 cm.
"""
import collections
import sys

import numpy as np

from sca_gym.dataset import load_dataset
from sca_gym.learning.model import load_model

K = int(sys.argv[1])
FOLDER = sys.argv[2] if len(sys.argv) > 2 else "models/icub_v2_5/nn-1cm"
model = load_model(FOLDER, K)
for kind in ("rejection", "collided", "balanced"):
    path = f"models/icub_v2_5/testsets/sm{K:02d}-{kind}.npz"
    data = load_dataset(path)
    names = data.manifest["pairs"]
    gamma, collided = model.gamma(data.features), data.collided(0.01)
    ff, fc = collided & (gamma > 0), ~collided & (gamma <= 0)
    mm = data.distance * 1000
    print(f"{kind}: {len(mm)} postures, {ff.sum()} false-free, {fc.sum()} false-collided; "
          "within 1/2/3/5 mm of 1 cm: "
          + " / ".join(f"{np.mean(np.abs(mm - 10) < w):.3f}" for w in (1, 2, 3, 5)))
    for tag, mask in (("false-free", ff), ("false-collided", fc)):
        if mask.any():
            top = collections.Counter(data.pair[mask].tolist()).most_common(4)
            print(f"  {tag}: distance 10/50/90 % {np.percentile(mm[mask], [10, 50, 90]).round(1)}"
                  f" mm; pairs {[('-'.join(names[p]), n) for p, n in top]}")
