"""One-off: the D point pairs of a trained nn-points model with the largest first-layer
weight columns (inputs on one scale), as names for ``sca-gym train --point-pairs``.

    python docs/results/points-inputs-trial/rank.py MODEL_FOLDER K D
"""
import sys

import numpy as np

from sca_gym.learning.model import load_model

folder, k, d = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
net = load_model(folder, k).network
norms = np.linalg.norm(net.network.weights[0][:, net.dim:], axis=0)
print(" ".join(f"'{net.points.names[i]}'" for i in np.argsort(-norms)[:d]))
