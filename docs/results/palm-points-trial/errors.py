"""One-off: where the shipped nn-paper network of a submodel errs on its rejection-sampled set
(palm boxes, collided below 1 mm):

    python docs/results/palm-points-trial/errors.py K [FOLDER]

The false-free and false-collided counts at Gamma = 0, their distance quantiles by the
paper geometry, and the closest link pairs of the errors and of all collided postures.
"""
import collections
import sys

import numpy as np

from sca_gym.dataset import load_dataset
from sca_gym.learning.model import load_model

K = int(sys.argv[1])
FOLDER = sys.argv[2] if len(sys.argv) > 2 else "models/icub_v2_5/nn-paper"
model = load_model(FOLDER, K)
data = load_dataset(f"models/icub_v2_5/testsets-paper/sm{K:02d}-rejection.npz")
names = data.manifest["pairs"]
gamma, collided = model.gamma(data.features), data.collided(0.001)
ff, fc = collided & (gamma > 0), ~collided & (gamma <= 0)
mm = data.distance * 1000
free = mm[~collided]
print(f"{len(mm)} postures, {ff.sum()} false-free, {fc.sum()} false-collided; free ones "
      "within 2 / 5 / 10 mm: " + " / ".join(f"{np.mean(free < w):.3f}" for w in (2, 5, 10)))
print(f"  collided ones in contact (distance 0): {np.mean(mm[collided] <= 0):.3f}")
for tag, mask in (("false-free", ff), ("false-collided", fc)):
    if mask.any():
        top = collections.Counter(data.pair[mask].tolist()).most_common(6)
        print(f"  {tag}: distance 10/50/90 % {np.percentile(mm[mask], [10, 50, 90]).round(1)}"
              f" mm; pairs {[('-'.join(names[p]), n) for p, n in top]}")
top = collections.Counter(data.pair[collided].tolist()).most_common(6)
print("  collided pairs overall:", [('-'.join(names[p]), n) for p, n in top])
