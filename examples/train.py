"""Train a stable-baselines3 agent (PPO or SAC) on an sca-gym reaching env, with progress.

    python examples/train.py --algo ppo --env sca_gym/ICubReachSafe-v0 \\
        --timesteps 200000 --n-envs 2 --seed 0 --out runs/ppo_safe
    python examples/train.py --algo sac --env sca_gym/ICubReachGoal-v0 --out runs/sac_her
    python examples/train.py --env sca_gym/ICubReachSafe-v0 --evaluate runs/ppo_safe/model.zip
    python examples/train.py --env sca_gym/ICubReachSafe-v0 \
        --env-kwargs '{"boundary": "1cm", "margin": 0.0, "penalty": 0.0}' --out runs/ppo_1cm

Shows SB3's progress bar; every ``--eval-freq`` steps it evaluates the deterministic
policy on ``--eval-episodes`` seeded episodes and logs ``eval/success_rate``,
``eval/return`` and ``eval/cost_steps`` (collision steps per episode: PyBullet
self-contacts, ``info["cost"]``, whether or not the env is filtered) to stdout, to SB3's
``progress.csv`` and, where tensorboard is installed, to TensorBoard. Goal-conditioned
envs (dict observations) train SAC with hindsight experience replay.

Writes into ``--out``: ``model.zip``, ``progress.csv``, ``curve.json`` (the evaluations
against steps: the learning curve) and ``eval.json`` (the final evaluation, and a random
policy's for comparison). ``--evaluate MODEL`` trains nothing: it evaluates a saved
model on ``--env`` (the same seeded episodes) and writes ``eval-<env>.json`` beside it,
e.g. a policy trained behind one set of boundary models, behind the shipped ones.
``--env-kwargs`` (JSON) go to ``gym.make`` for training and evaluation alike, e.g. the
safe envs' ``boundary`` (a shipped set's margin or a model folder), ``margin`` and
``penalty`` (by default ``sca_gym.envs.safe.SAFE_FILTER``'s; the example above trains
behind the plain 1 cm filter).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import time

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

import sca_gym  # noqa: F401  (registers the environments)


def evaluate(model, env_id: str, episodes: int, seed: int = 10_000,
             env_kwargs: dict | None = None) -> dict:
    """Success rate, return, collision steps of ``model``'s deterministic policy."""
    env = gym.make(env_id, **(env_kwargs or {}))
    success, cost_steps, any_cost, returns, final_distance = [], [], [], [], []
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        done, cost, total = False, 0, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            cost += info["cost"] > 0
            total += float(reward)
            done = terminated or truncated
        success.append(info["is_success"])
        cost_steps.append(cost)
        any_cost.append(cost > 0)
        returns.append(total)
        final_distance.append(float(np.sum(info["distance"])))
    env.close()
    return {"episodes": episodes, "success_rate": float(np.mean(success)),
            "return": float(np.mean(returns)),
            "collision_steps_per_episode": float(np.mean(cost_steps)),
            "episodes_with_collision": float(np.mean(any_cost)),
            "final_distance_m": float(np.mean(final_distance))}


class SafetyEval(BaseCallback):
    """Every ``freq`` environment steps: evaluate, log, and extend the learning curve."""

    def __init__(self, env_id: str, freq: int, episodes: int, path: str,
                 env_kwargs: dict | None = None) -> None:
        super().__init__()
        self.env_id, self.freq, self.episodes, self.path = env_id, freq, episodes, path
        self.env_kwargs = env_kwargs
        self.curve: list[dict] = []
        self._next = freq

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.freq
            self.evaluate()
        return True

    def evaluate(self) -> dict:
        result = {"timesteps": int(self.num_timesteps),
                  **evaluate(self.model, self.env_id, self.episodes,
                             env_kwargs=self.env_kwargs)}
        self.curve.append(result)
        self.logger.record("eval/success_rate", result["success_rate"])
        self.logger.record("eval/return", result["return"])
        self.logger.record("eval/cost_steps", result["collision_steps_per_episode"])
        self.logger.dump(self.num_timesteps)
        with open(self.path, "w") as fh:
            json.dump(self.curve, fh, indent=1)
        return result


class _Random:
    """The uniform random policy, for comparison."""

    def __init__(self, space, seed: int) -> None:
        self.space = space
        space.seed(seed)

    def predict(self, obs, deterministic: bool = True):
        return self.space.sample(), None


def _env_kwargs(text: str) -> dict:
    """``--env-kwargs``: a JSON object."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise argparse.ArgumentTypeError(f"not JSON ({err}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object, got {text!r}")
    return value


def make_model(algo: str, env, seed: int):
    from stable_baselines3 import PPO, SAC, HerReplayBuffer

    goal = isinstance(env.observation_space, gym.spaces.Dict)
    policy = "MultiInputPolicy" if goal else "MlpPolicy"
    if algo == "ppo":
        return PPO(policy, env, seed=seed, device="cpu", verbose=0)
    kwargs = ({"replay_buffer_class": HerReplayBuffer,
               "replay_buffer_kwargs": {"n_sampled_goal": 4,
                                        "goal_selection_strategy": "future"}}
              if goal else {})
    return SAC(policy, env, seed=seed, device="cpu", verbose=0, learning_starts=1000,
               **kwargs)


def evaluate_saved(path: str, algo: str, env_id: str, episodes: int,
                   env_kwargs: dict | None = None) -> dict:
    """Evaluate a saved model on ``env_id``; written to ``eval-<env>.json`` beside it."""
    from stable_baselines3 import PPO, SAC

    if not os.path.isfile(path):
        raise SystemExit(f"no saved model at {path}")
    model = (PPO if algo == "ppo" else SAC).load(path, device="cpu")
    report = {"model": path, "env": env_id, "algo": algo, "env_kwargs": env_kwargs or {},
              "eval": evaluate(model, env_id, episodes, env_kwargs=env_kwargs)}
    out = os.path.join(os.path.dirname(path) or ".",
                       f"eval-{env_id.split('/')[-1]}.json")
    with open(out, "w") as fh:
        json.dump(report, fh, indent=2)
    print(json.dumps(report, indent=2))
    return report


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--algo", choices=("ppo", "sac"), default="ppo", help="SB3 algorithm")
    parser.add_argument("--env", default="sca_gym/ICubReachSafe-v0", help="environment id")
    parser.add_argument("--timesteps", type=int, default=200_000, help="training steps")
    parser.add_argument("--n-envs", type=int, default=1,
                        help="parallel envs (subprocess vector env when > 1)")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument("--eval-freq", type=int, default=20_000,
                        help="environment steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=20, help="episodes per evaluation")
    parser.add_argument("--out", default="runs/train", help="output folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--evaluate", metavar="MODEL",
                        help="evaluate this saved model.zip on --env instead of training")
    parser.add_argument("--env-kwargs", type=_env_kwargs, default={}, metavar="JSON",
                        help="keyword arguments of gym.make, a JSON object")
    args = parser.parse_args(argv)
    if args.evaluate:
        return evaluate_saved(args.evaluate, args.algo, args.env, args.eval_episodes,
                              args.env_kwargs)
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    os.makedirs(args.out, exist_ok=True)
    vec = SubprocVecEnv if args.n_envs > 1 else DummyVecEnv
    # "module:id" makes gymnasium import sca_gym (and register its envs) in each
    # subprocess, whatever their start method
    env_id = args.env if ":" in args.env else f"sca_gym:{args.env}"
    env = make_vec_env(env_id, n_envs=args.n_envs, seed=args.seed, vec_env_cls=vec,
                       env_kwargs=args.env_kwargs)
    model = make_model(args.algo, env, args.seed)
    formats = ["stdout", "csv"] + (["tensorboard"] if importlib.util.find_spec(
        "tensorboard") else [])
    model.set_logger(configure(args.out, formats))
    callback = SafetyEval(args.env, max(args.eval_freq // args.n_envs, 1) * args.n_envs,
                          args.eval_episodes, os.path.join(args.out, "curve.json"),
                          args.env_kwargs)
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=callback,
                progress_bar=not args.no_progress)
    minutes = (time.perf_counter() - start) / 60
    model.save(os.path.join(args.out, "model.zip"))
    final = callback.evaluate()
    report = {"env": args.env, "env_kwargs": args.env_kwargs, "algo": args.algo,
              "timesteps": args.timesteps,
              "n_envs": args.n_envs, "seed": args.seed, "train_minutes": minutes,
              "eval": final,
              "random_policy_eval": evaluate(_Random(env.action_space, args.seed), args.env,
                                             args.eval_episodes, env_kwargs=args.env_kwargs)}
    with open(os.path.join(args.out, "eval.json"), "w") as fh:
        json.dump(report, fh, indent=2)
    env.close()
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
