"""One-off: the mined networks (FOLDER) against the shipped ones: held-out sets, the
committed planning queries' Gamma, and the parity policies behind the filter.

    python docs/results/agent-mining-trial/evaluate.py FOLDER 4 2
"""
import json
import runpy
import sys

import numpy as np
import sca_gym.envs  # noqa: F401
from sca_gym.planners.queries import load_queries
from stable_baselines3 import PPO

from sca_gym.boundary import Boundary
from sca_gym.learning.evaluate import evaluate_model
from sca_gym.learning.model import load_model
from sca_gym.robot import ICub

folder, ks = sys.argv[1], [int(k) for k in sys.argv[2:]]
robot = ICub()
report = {}
for k in ks:
    for name, f in (("shipped", "models/icub_v2_5/nn-1cm"), ("mined", folder)):
        m = load_model(f, k, robot)
        report[f"sm{k:02d} {name}"] = {
            kind: {x: round(float(v), 4) for x, v in evaluate_model(
                m, f"models/icub_v2_5/testsets/sm{k:02d}-{kind}.npz").items()
                if x in ("accuracy", "false_free_rate")}
            for kind in ("balanced", "uniform", "rejection", "limits")}
        print(k, name, report[f"sm{k:02d} {name}"], flush=True)
new, old = Boundary.load(folder), Boundary.load()
ends = []
for q in load_queries()["queries"]:
    for end in ("start", "goal"):
        x = np.asarray(q[end])
        ends.append((q["name"], end, float(np.min(new.gamma(x))), float(np.min(old.gamma(x)))))
report["query ends below margin 2 (mined, shipped)"] = [
    sum(e[2] < 2 for e in ends), sum(e[3] < 2 for e in ends)]
print("query ends with min Gamma < 2 (mined, shipped):",
      report["query ends below margin 2 (mined, shipped)"], flush=True)
# the parity policies behind the mined networks in the plain filter (margin 0, no
# penalty), through the training example's own evaluation (the same seeded episodes)
evaluate = runpy.run_path("examples/train.py")["evaluate"]
b = Boundary.load(folder, backend="native", dtype=np.float32)
runs = []
for s in range(3):
    model = PPO.load(f"results/rl/ppo/ICubReachSafe-v0/seed{s}/model.zip", device="cpu")
    result = evaluate(model, "sca_gym/ICubReachSafe-v0", 50,
                      env_kwargs={"boundary": b, "margin": 0.0, "penalty": 0.0})
    runs.append({k: result[k] for k in ("success_rate", "collision_steps_per_episode")})
report["parity policies behind the mined filter"] = runs
print(runs, "mean collision steps", np.mean([r["collision_steps_per_episode"] for r in runs]),
      "success", np.mean([r["success_rate"] for r in runs]))
json.dump(report, open(f"{folder}/../evaluation.json", "w"), indent=1)  # beside FOLDER
