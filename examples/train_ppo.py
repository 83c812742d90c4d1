"""Train a stable-baselines3 PPO agent on an sca-gym reaching env and evaluate it.

    python examples/train_ppo.py --env sca_gym/ICubReachSafe-v0 --timesteps 200000 \\
        --out runs/ppo_safe

Writes ``<out>/model.zip`` and ``<out>/eval.json`` (success rate, collision steps per
episode, share of episodes with a self-collision, over ``--eval-episodes`` seeded
episodes with the deterministic policy). Collisions are PyBullet self-contacts
(``info["cost"]``), whether or not the env is filtered.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO

import sca_gym  # noqa: F401  (registers the environments)


def evaluate(model, env_id: str, episodes: int, seed: int = 10_000) -> dict:
    env = gym.make(env_id)
    success, cost_steps, any_cost, final_distance = [], [], [], []
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        done, cost = False, 0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            cost += info["cost"] > 0
            done = terminated or truncated
        success.append(info["is_success"])
        cost_steps.append(cost)
        any_cost.append(cost > 0)
        final_distance.append(float(np.sum(info["distance"])))
    env.close()
    return {"episodes": episodes, "success_rate": float(np.mean(success)),
            "collision_steps_per_episode": float(np.mean(cost_steps)),
            "episodes_with_collision": float(np.mean(any_cost)),
            "final_distance_m": float(np.mean(final_distance))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--env", default="sca_gym/ICubReachSafe-v0")
    parser.add_argument("--timesteps", type=int, default=200_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--out", default="runs/ppo")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    env = gym.make(args.env)
    model = PPO("MlpPolicy", env, seed=args.seed, device="cpu", verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, progress_bar=False)
    minutes = (time.perf_counter() - start) / 60
    model.save(os.path.join(args.out, "model.zip"))
    report = {"env": args.env, "timesteps": args.timesteps, "seed": args.seed,
              "train_minutes": minutes, "eval": evaluate(model, args.env, args.eval_episodes)}
    random_eval = evaluate(_Random(env.action_space, args.seed), args.env, args.eval_episodes)
    report["random_policy_eval"] = random_eval
    with open(os.path.join(args.out, "eval.json"), "w") as fh:
        json.dump(report, fh, indent=2)
    print(json.dumps(report, indent=2))


class _Random:
    """The uniform random policy, for comparison."""

    def __init__(self, space, seed: int) -> None:
        self.space = space
        space.seed(seed)

    def predict(self, obs, deterministic: bool = True):
        return self.space.sample(), None


if __name__ == "__main__":
    main()
