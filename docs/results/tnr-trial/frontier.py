"""One-off trial: Table VI's two targets together (mean accuracy >= 0.985 and mean TNR
>= 0.99). The arm networks' validation rows (as validation.py) give, per target TNR t
of the arm networks 1, 2, 3 (the others keep their zero: their validation TNR is 0.994
or more), the change of their accuracy and TNR; added to Table VI's rows
(docs/results/report-paper-points/report.json), an estimate of Table VI's means under
that calibration. An estimate: Table VI's splits are other networks, trained on 4/5
of the records each.

    python docs/results/tnr-trial/frontier.py

Prints and writes frontier.json beside this file.
"""
import json
import os

import numpy as np

from sca_gym.dataset import load_dataset
from sca_gym.learning.calibration import tnr_offset
from sca_gym.learning.metrics import confusion
from sca_gym.learning.model import load_model
from sca_gym.learning.train import TrainConfig, _split

report = json.load(open("docs/results/report-paper-points/report.json"))["submodels"]
table = {k: e["nn"]["mean"] for k, e in report.items()}
val = {}
for k in (1, 2, 3):
    model = load_model("models/icub_v2_5/nn-paper", k)
    c = model.card["training"]["config"]
    train = load_dataset(f"data/train-paper/sm{k:02d}")
    rows = _split(len(train.features), TrainConfig(seed=c["seed"], val_share=c["val_share"]))[0]
    val[k] = model.gamma(train.features[rows]), train.collided(model.margin)[rows]
out = []
for t in (None, 0.980, 0.982, 0.984, 0.985, 0.986, 0.988, 0.990):
    acc, tnr = dict((k, m["accuracy"]) for k, m in table.items()), dict(
        (k, m["TNR"]) for k, m in table.items())
    for k, (g, y) in val.items():
        b = 0.0 if t is None else tnr_offset(g[y], t)
        before, after = confusion(y, g), confusion(y, g - np.nextafter(b, np.inf))
        acc[str(k)] += after["accuracy"] - before["accuracy"]
        tnr[str(k)] += after["TNR"] - before["TNR"]
    row = {"arm_tnr": t, "mean_accuracy": float(np.mean(list(acc.values()))),
           "mean_TNR": float(np.mean(list(tnr.values())))}
    print(f"arm networks at validation TNR {t}: Table VI estimate accuracy "
          f"{row['mean_accuracy']:.5f}, TNR {row['mean_TNR']:.5f}", flush=True)
    out.append(row)
json.dump(out, open(os.path.join(os.path.dirname(__file__), "frontier.json"), "w"), indent=1)
