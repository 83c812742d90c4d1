"""One-off: the held-out metrics of model folders side by side (the committed test sets).

    python docs/results/points-inputs-trial/evaluate.py K FOLDER [FOLDER ...]

Prints, per folder, accuracy on the balanced and rejection sets, the false-free rate
on the uniform and joint-limit sets and the near bucket's accuracy on the balanced set.
"""
import sys

from sca_gym.learning.evaluate import evaluate_model
from sca_gym.learning.model import load_model

k = int(sys.argv[1])
print(f"{'folder':<34}{'balanced':>9}{'rejection':>10}{'unif ff':>9}{'lim ff':>8}{'near':>7}")
for folder in sys.argv[2:]:
    model = load_model(folder, k)
    m = {kind: evaluate_model(model, f"models/icub_v2_5/testsets/sm{k:02d}-{kind}.npz")
         for kind in ("balanced", "rejection", "uniform", "limits")}
    near = m["balanced"]["by_bucket"]["near"]
    print(f"{folder:<34}{m['balanced']['accuracy']:>9.4f}{m['rejection']['accuracy']:>10.4f}"
          f"{m['uniform']['false_free_rate']:>9.4f}{m['limits']['false_free_rate']:>8.4f}"
          f"{near:>7.4f}", flush=True)
