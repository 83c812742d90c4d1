"""One-off: the parity policies (unfiltered, and trained behind SAFE_FILTER) on 100 other
seeded episodes (seeds 20000 on; the training runs evaluate on 10000 on), each env with
its registered defaults, through the training example's own evaluation. Writes
heldout.json beside this file.

    python docs/results/rl-ppo-filters/heldout.py
"""
import json
import os
import runpy

import numpy as np
from stable_baselines3 import PPO

HERE = os.path.dirname(os.path.abspath(__file__))
evaluate = runpy.run_path(os.path.join(HERE, "..", "..", "..", "examples", "train.py"))[
    "evaluate"]
STUDIES = (("unfiltered", "results/rl/ppo", "ICubReach-v0"),
           ("SAFE_FILTER", "results/rl/ppo-3cm-margin-penalty", "ICubReachSafe-v0"))
out = {}
for name, root, env_id in STUDIES:
    runs = [evaluate(PPO.load(f"{root}/{env_id}/seed{seed}/model.zip", device="cpu"),
                     f"sca_gym/{env_id}", 100, seed=20_000) for seed in range(3)]
    out[name] = {"runs": runs, **{key: float(np.mean([r[key] for r in runs])) for key in (
        "success_rate", "collision_steps_per_episode")}}
    print(name, {k: v for k, v in out[name].items() if k != "runs"}, flush=True)
with open(os.path.join(HERE, "heldout.json"), "w") as fh:
    json.dump(out, fh, indent=1)
