"""One-off trial: label the postures filtered PPO agents visit near the boundary of one
submodel (and perturbations of them) with the exact meshes, add them to the shipped
training set, retrain the same network, save it beside the shipped set's other models.

    python docs/results/agent-mining-trial/mine.py K OUT_FOLDER
"""
import copy
import json
import os
import shutil
import sys
import time

import gymnasium as gym
import numpy as np
import sca_gym.envs  # noqa: F401
import torch
from stable_baselines3 import PPO

from sca_gym.boundary import Boundary
from sca_gym.dataset import load_dataset
from sca_gym.learning.model import BoundaryModel, load_model
from sca_gym.learning.train import TrainConfig, train_network
from sca_gym.mesh_checker import MeshChecker
from sca_gym.robot import ICub
from sca_gym.submodels import submodel

k, out = int(sys.argv[1]), sys.argv[2]
robot = ICub()
boundary = Boundary.load(backend="native", dtype=np.float32)
mc = MeshChecker(robot)
sm = submodel(k)
idx = np.array(robot.index(sm.joints))
span = robot.upper[idx] - robot.lower[idx]
t0 = time.time()
visited = []
for s in range(3):  # the agents' own states, on episodes other than the evaluation seeds
    model = PPO.load(f"results/rl/ppo/ICubReachSafe-v0/seed{s}/model.zip", device="cpu")
    env = gym.make("sca_gym/ICubReachSafe-v0")
    for ep in range(100):
        obs, info = env.reset(seed=20000 + 1000 * s + ep)
        done = False
        while not done:
            a, _ = model.predict(obs, deterministic=True)
            obs, _, term, trunc, _ = env.step(a)
            visited.append(env.unwrapped.posture())
            done = term or trunc
visited = np.array(visited)
g = np.asarray(boundary.gamma(visited.astype(np.float32)))[:, k - 1]
near = visited[g < 3.0]
rng = np.random.default_rng(k)
reps = max(1, 20000 // max(len(near), 1))
qs = np.repeat(near, reps, axis=0)
qs[:, idx] += rng.normal(0.0, 0.01, (len(qs), len(idx))) * span  # 1 % of each range
qs[:, idx] = np.clip(qs[:, idx], robot.lower[idx], robot.upper[idx])
qs = np.vstack([near, qs])
d = np.array([mc.distances(q, [k])[0] for q in qs])
print(f"{len(visited)} visited, {len(near)} with Gamma_{k} < 3, {len(qs)} labelled "
      f"({(d < 0.01).mean():.2f} collided), {time.time() - t0:.0f} s", flush=True)
feats = np.clip((qs[:, idx] - robot.lower[idx]) / span, 0, 1).astype(np.float32)
shipped = load_model("models/icub_v2_5/nn-1cm", k, robot)
base = load_dataset(shipped.card["dataset"]["path"])
x = np.vstack([base.features, feats])
y = np.concatenate([base.collided(0.01), d < 0.01])
cfg = TrainConfig(seed=0, hidden=tuple(shipped.card["training"]["config"]["hidden"]),
                  max_minutes=15.0)
torch.set_num_threads(1)
network, info = train_network(x, y, cfg)
info.pop("history")
card = copy.deepcopy(shipped.card)
card["training"] = {"command": "docs/results/agent-mining-trial/mine.py", **info,
                    "mined_records": int(len(qs))}
card["metrics"] = {}
os.makedirs(out, exist_ok=True)
for f in os.listdir("models/icub_v2_5/nn-1cm"):
    if not os.path.exists(os.path.join(out, f)):
        shutil.copy(os.path.join("models/icub_v2_5/nn-1cm", f), out)
BoundaryModel(network, card).save(out)
np.savez(os.path.join(out, f"mined-sm{k:02d}.npz"), q=qs, d=d)
print(json.dumps({kk: v for kk, v in info.items() if not isinstance(v, (list, dict))}))
