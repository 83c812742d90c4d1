"""One-off: how steep each network's Gamma is across its boundary, in Gamma units per mm
of mesh distance (least squares over the balanced set's records within 5 mm of the
threshold), and the gradient norm there.

    python docs/results/around/slope.py K FOLDER [FOLDER ...]
"""
import sys

import numpy as np

from sca_gym.dataset import load_dataset
from sca_gym.learning.model import load_model

k = int(sys.argv[1])
data = load_dataset(f"models/icub_v2_5/testsets/sm{k:02d}-balanced.npz")
for folder in sys.argv[2:]:
    model = load_model(folder, k)
    margin = model.card["margin_m"] if "margin_m" in model.card else 0.01
    near = np.abs(data.distance - margin) < 0.005
    g = model.gamma(data.features[near])
    d = 1e3 * (data.distance[near] - margin)
    a, b = np.polyfit(d, g, 1)
    print(f"{folder:<34} Gamma ~ {a:.2f} per mm (d - margin) + {b:.2f};"
          f" |Gamma| median {np.median(np.abs(g)):.2f} within 5 mm", flush=True)
