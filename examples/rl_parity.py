"""Safe-RL parity: train on the unfiltered and the filtered env over seeds, then plot.

    python examples/rl_parity.py --algo ppo --timesteps 200000 --seeds 0 1 2 \\
        --jobs 2 --root results/rl/ppo
    python examples/rl_parity.py --filtered-kwargs '{"boundary": "3cm", "margin": 0.0}' \\
        --baseline results/rl/ppo --jobs 2 --root results/rl/ppo-3cm-penalty

Runs ``examples/train.py`` for every (env, seed) whose ``ROOT/ENV/seedK/eval.json`` is
missing (finished runs are kept, so an interrupted study resumes; a run cut short
starts again), ``--jobs`` at a time, one torch thread each. Then draws the learning
curves (success and collision steps per episode against steps, mean and min-max over
seeds) to ``ROOT/curves.png``, writes them with the parity verdict to
``ROOT/curves.json`` (``sca-gym plot curves ROOT --compare ...``) and prints it: the
filtered env's final success is to be at least the unfiltered one's minus 0.05, with
50x fewer collision steps. ``--filtered-kwargs`` (JSON) go to the filtered env's
``gym.make`` (a variant of the filter); ``--baseline ROOT`` takes the unfiltered runs
from another study's root instead of training them again (copied in).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

from sca_gym.cli import main as sca_gym

TRAIN = os.path.join(os.path.dirname(os.path.abspath(__file__)), "train.py")


def run_dir(root: str, env: str, seed: int) -> str:
    """Where one run writes: ``ROOT/ENV/seedK`` (the layout ``sca-gym plot curves`` reads)."""
    return os.path.join(root, env, f"seed{seed}")


def train_command(env: str, seed: int, args: argparse.Namespace) -> list[str]:
    command = [sys.executable, TRAIN, "--algo", args.algo, "--env", f"sca_gym/{env}",
               "--timesteps", str(args.timesteps), "--seed", str(seed),
               "--eval-freq", str(args.eval_freq), "--eval-episodes",
               str(args.eval_episodes), "--out", run_dir(args.root, env, seed),
               "--no-progress"]
    if env == args.envs[1] and args.filtered_kwargs:
        command += ["--env-kwargs", json.dumps(args.filtered_kwargs)]
    return command


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--algo", choices=("ppo", "sac"), default="ppo")
    parser.add_argument("--envs", nargs=2, default=("ICubReach-v0", "ICubReachSafe-v0"),
                        metavar=("UNFILTERED", "FILTERED"), help="env ids without sca_gym/")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--timesteps", type=int, default=200_000)
    parser.add_argument("--eval-freq", type=int, default=25_000)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--jobs", type=int, default=1, help="runs at a time")
    parser.add_argument("--root", default="results/rl/ppo", help="output folder")
    parser.add_argument("--filtered-kwargs", type=json.loads, default={}, metavar="JSON",
                        help="gym.make keyword arguments of the filtered env, a JSON "
                        "object (default: its registered filter, SAFE_FILTER)")
    parser.add_argument("--baseline", metavar="ROOT",
                        help="copy the unfiltered env's finished runs from this root")
    args = parser.parse_args(argv)
    if args.baseline:
        for seed in args.seeds:
            src, dst = (run_dir(r, args.envs[0], seed) for r in (args.baseline, args.root))
            if os.path.exists(os.path.join(src, "eval.json")) and not os.path.exists(dst):
                shutil.copytree(src, dst)
    # alternate the envs, so that a study cut short holds both at the same seeds
    todo = [(env, seed) for seed in args.seeds for env in args.envs
            if not os.path.exists(os.path.join(run_dir(args.root, env, seed), "eval.json"))]
    environ = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

    def run(job: tuple[str, int]) -> int:
        env, seed = job
        folder = run_dir(args.root, env, seed)
        os.makedirs(folder, exist_ok=True)
        log = os.path.join(folder, "train.log")
        print(f"training {env} seed {seed} (log: {log})", flush=True)
        with open(log, "w") as fh:
            return subprocess.run(train_command(env, seed, args), stdout=fh,
                                  stderr=subprocess.STDOUT, env=environ).returncode

    with ThreadPoolExecutor(max(args.jobs, 1)) as pool:
        codes = list(pool.map(run, todo))
    failed = [job for job, code in zip(todo, codes, strict=True) if code != 0]
    if failed:
        print(f"failed runs (see their train.log): {failed}", file=sys.stderr)
        return 1
    return sca_gym(["plot", "curves", args.root, "--compare", *args.envs,
                    "--out", os.path.join(args.root, "curves.png"),
                    "--json", os.path.join(args.root, "curves.json")])


if __name__ == "__main__":
    sys.exit(main())
