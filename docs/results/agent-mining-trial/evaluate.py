"""One-off: the mined networks (FOLDER) against the shipped ones: held-out sets, the
committed planning queries' Gamma, and the parity policies behind the filter.

    python docs/results/agent-mining-trial/evaluate.py FOLDER 4 2
"""
import json
import sys

import gymnasium as gym
import numpy as np
import sca_gym.envs  # noqa: F401
from sca_gym.planners.queries import load_queries
from stable_baselines3 import PPO

from sca_gym.boundary import Boundary
from sca_gym.learning.evaluate import evaluate_model
from sca_gym.learning.model import load_model
from sca_gym.robot import ICub
from sca_gym.safety_filter import SafetyFilter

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
b = Boundary.load(folder, backend="native", dtype=np.float32)
runs = []
for s in range(3):
    model = PPO.load(f"results/rl/ppo/ICubReachSafe-v0/seed{s}/model.zip", device="cpu")
    env = SafetyFilter(gym.make("sca_gym/ICubReach-v0"), b)
    succ, cost = [], []
    for ep in range(50):
        obs, info = env.reset(seed=10000 + ep)
        done, c = False, 0
        while not done:
            a, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(a)
            c += info["cost"] > 0
            done = term or trunc
        succ.append(info["is_success"])
        cost.append(c)
    runs.append({"success_rate": float(np.mean(succ)),
                 "collision_steps_per_episode": float(np.mean(cost))})
report["parity policies behind the mined filter"] = runs
print(runs, "mean collision steps", np.mean([r["collision_steps_per_episode"] for r in runs]),
      "success", np.mean([r["success_rate"] for r in runs]))
json.dump(report, open(f"{folder}/../evaluation.json", "w"), indent=1)  # beside FOLDER
