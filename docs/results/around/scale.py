"""One-off: a copy of a set folder whose submodel K network has Gamma scaled by C (the
last layer's weights and bias times C: the same zero set, a flatter or steeper Gamma).

    python docs/results/around/scale.py SET_FOLDER K C OUT_FOLDER
"""
import shutil
import sys

from sca_gym.learning.model import load_model

src, k, c, out = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
shutil.copytree(src, out, dirs_exist_ok=True)
model = load_model(src, k)
net = getattr(model.network, "network", model.network)
net.weights[-1] = net.weights[-1] * c
net.biases[-1] = net.biases[-1] * c
model.card["gamma_scaled_by"] = c
model.save(out)
print("wrote", out)
