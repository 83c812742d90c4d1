"""One-off: the parity policies (unfiltered, and trained behind SAFE_FILTER) on 100 other
seeded episodes (seeds 20000 on; the training runs evaluate on 10000 on), each env with
its registered defaults. Writes heldout.json beside this file.

    python docs/results/rl-ppo-filters/heldout.py
"""
import json
import os

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO

import sca_gym  # noqa: F401  (registers the environments)

STUDIES = (("unfiltered", "results/rl/ppo", "ICubReach-v0"),
           ("SAFE_FILTER", "results/rl/ppo-3cm-margin-penalty", "ICubReachSafe-v0"))
out = {}
for name, root, env_id in STUDIES:
    runs = []
    for seed in range(3):
        model = PPO.load(f"{root}/{env_id}/seed{seed}/model.zip", device="cpu")
        env = gym.make(f"sca_gym/{env_id}")
        success, cost = [], []
        for ep in range(100):
            obs, info = env.reset(seed=20000 + ep)
            done, steps = False, 0
            while not done:
                action, _ = model.predict(obs, deterministic=True)
                obs, _, terminated, truncated, info = env.step(action)
                steps += info["cost"] > 0
                done = terminated or truncated
            success.append(info["is_success"])
            cost.append(steps)
        runs.append({"success_rate": float(np.mean(success)),
                     "collision_steps_per_episode": float(np.mean(cost))})
    out[name] = {"runs": runs,
                 "success": float(np.mean([r["success_rate"] for r in runs])),
                 "collision_steps": float(np.mean([r["collision_steps_per_episode"]
                                                   for r in runs]))}
    print(name, out[name], flush=True)
with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "heldout.json"),
          "w") as fh:
    json.dump(out, fh, indent=1)
