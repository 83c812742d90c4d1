"""One-off: do the safe envs' filtered steps keep their rows' promise? A constant-action
policy (the bench's), 20 episodes per env behind the registered filter (SAFE_FILTER);
per step, whether some controlled Gamma_i fell more than 0.5 below L_i = min(Gamma_i -
d_i, m_i); at each collision step, whether the env moved as the filter predicted.

    python docs/results/models-sm2/filter_promise.py
"""
import gymnasium as gym
import numpy as np
import sca_gym.envs  # noqa: F401 (registers the envs)

import sca_gym
from sca_gym.benchmarks.env import ENVS

for name in ENVS:
    env = gym.make(name.replace("-v0", "Safe-v0"))
    filt = env
    while not isinstance(filt, sca_gym.SafetyFilter):
        filt = filt.env
    base, boundary = env.unwrapped, filt.boundary
    margins = filt.margin
    m = np.array([margins.get(k, 0.0) if isinstance(margins, dict) else margins
                  for k in range(1, 11)])
    collisions = broken_there = off_track = broken = steps = 0
    for ep in range(20):
        env.reset(seed=ep)
        held = np.random.default_rng(ep).uniform(-1, 1, env.action_space.shape).astype(
            np.float32)
        done = False
        while not done:
            g0 = boundary.gamma(base.posture()).astype(float)
            _, _, terminated, truncated, info = env.step(held)
            q1 = base.posture()
            g1 = boundary.gamma(q1).astype(float)
            promise = np.minimum(g0 - np.log(np.maximum(g0 - m + 1, np.exp(-1))), m)
            b = bool(((g1 < promise - 0.5) & filt.controlled).any())
            broken, steps = broken + b, steps + 1
            if info["cost"] > 0:
                collisions += 1
                broken_there += b
                off_track += bool(np.abs(q1 - filt._next).max() > 1e-3)
            done = terminated or truncated
    print(f"{name}: {broken} of {steps} filtered steps break their promise; "
          f"{collisions} collision steps, {broken_there} of them after a broken promise, "
          f"{off_track} where the env did not move as the filter predicted", flush=True)
