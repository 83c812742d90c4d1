"""``sca-gym bench env``: what the safety filter does to a random policy, and its cost.

For each reaching env, ``episodes`` episodes of a uniform random policy run twice with
the same seeds (env and actions): unfiltered, and behind :class:`SafetyFilter`, the two
alternating episode by episode after an untimed warm-up episode of each. Then the same
for a policy that holds one random action per episode, which drives the joints to their
limits as trained deterministic policies do (its collision figures). Per run:
self-collision steps per episode (PyBullet contacts, ``info["cost"]``), share of
episodes with any collision, filter fallbacks, env steps per second. The filter's own
time per step (``SafetyFilter.last_info["seconds"]``) is measured for every QP back end on the
same postures and actions (``timing_episodes`` episodes each). The filtered episodes
step the filter wrapper, as users do, so the default filter computes each next
posture's rows during the env's step (``SafetyFilter(overlap=...)``). Outputs: table,
JSON, PNG.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from ..boundary import Boundary
from ..boundary.boundary import models_label
from ..io import save_figure
from ..qp import SOLVERS
from ..safety_filter import SafetyFilter
from .timing import emit

ENVS = ("sca_gym/ICubReach-v0", "sca_gym/ICubReachBimanual-v0")


def _episode(env, seed: int, filt: SafetyFilter | None, constant: bool = False) -> dict:
    """One episode of the seeded random policy (``constant``: one random action held
    the whole episode); its time, cost and filter record."""
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    cost, steps, fallbacks, modified, filter_s, done = 0, 0, 0, 0, [], False
    held = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
    start = time.perf_counter()
    while not done:
        action = held if constant else rng.uniform(-1.0, 1.0, env.action_space.shape
                                                   ).astype(np.float32)
        # filtered: through the wrapper's step, as users step it (the overlap included)
        _, _, terminated, truncated, info = (env if filt is None else filt).step(action)
        if filt is not None:
            filter_s.append(filt.last_info["seconds"])
            fallbacks += info["filter"]["status"] != "ok"
            modified += info["filter"]["modified"]
        cost += info["cost"] > 0
        steps += 1
        done = terminated or truncated
    return {"seconds": time.perf_counter() - start, "cost": cost, "steps": steps,
            "fallbacks": fallbacks, "modified": modified, "filter_s": filter_s}


def _summary(runs: list[dict], filtered: bool) -> dict:
    steps = sum(r["steps"] for r in runs)
    out = {"episodes": len(runs), "steps": steps,
           "collision_steps_per_episode": float(np.mean([r["cost"] for r in runs])),
           "episodes_with_collision": float(np.mean([r["cost"] > 0 for r in runs])),
           "steps_per_s": steps / sum(r["seconds"] for r in runs)}
    if filtered:
        filter_s = np.concatenate([r["filter_s"] for r in runs])
        out.update(fallbacks=int(sum(r["fallbacks"] for r in runs)),
                   modified_share=sum(r["modified"] for r in runs) / steps,
                   filter_median_ms=float(np.median(filter_s) * 1e3),
                   filter_mean_ms=float(np.mean(filter_s) * 1e3))
    return out


def _episodes(env, episodes: int, seed: int, filt: SafetyFilter | None) -> dict:
    return _summary([_episode(env, seed + ep, filt) for ep in range(episodes)],
                    filt is not None)


def _paired(env, episodes: int, seed: int, filters: dict[str, SafetyFilter | None],
            progress: bool, constant: bool = False) -> dict:
    """The same seeded episodes unfiltered and behind each filter (name: filter, None
    for unfiltered), alternating, so that a drift of the machine's speed falls on every
    run alike; one untimed episode of each first (PyBullet's caches, the compiled
    kernels' loading)."""
    for warm_up in filters.values():
        _episode(env, seed + episodes, warm_up)
    runs: dict[str, list] = {name: [] for name in filters}
    for ep in tqdm(range(episodes), desc="episodes", unit="episode", disable=not progress,
                   leave=False):
        for name, filt in filters.items():
            runs[name].append(_episode(env, seed + ep, filt, constant))
    return {name: _summary(runs[name], filt is not None) for name, filt in filters.items()}


def run(episodes: int = 100, seed: int = 0, timing_episodes: int = 5,
        margin: float | dict | None = None, models: str = "icub_v2_5",
        model_margin: str | None = None, out: str | None = None, plot: str | None = None,
        progress: bool = True) -> dict:
    """Run the benchmark; returns the report (also written to ``out`` as JSON). The
    filter is the safe envs' (``sca_gym.envs.safe.SAFE_FILTER``) where ``model_margin``
    (the model set: "1cm", "3cm") and ``margin`` (Gamma's) are not given."""
    from sca_gym.envs.safe import SAFE_FILTER

    model_margin = SAFE_FILTER["boundary"] if model_margin is None else model_margin
    margin = dict(SAFE_FILTER["margin"]) if margin is None else margin
    # the filter's default evaluator: the compiled kernel in float32
    boundary = Boundary.load(models, model_margin, backend="native", dtype=np.float32)
    boundary.gamma_and_grad(boundary.robot.zero().astype(np.float32))  # compile first
    report = {"benchmark": "safety filter on a random policy", "episodes": episodes,
              "seed": seed, "models": models_label(models, model_margin),
              "gamma_margin": {str(k): v for k, v in margin.items()} if isinstance(
                  margin, dict) else margin, "envs": {}}
    for env_id in ENVS:
        env = gym.make(env_id).unwrapped  # TimeLimit re-added below, same for both runs
        env = gym.wrappers.TimeLimit(env, gym.spec(env_id).max_episode_steps)
        filt = SafetyFilter(env, boundary, solver="daqp", margin=margin)
        runs = {"unfiltered": None, "filtered": filt}
        if filt.overlap:  # what computing the rows during the env's step takes off
            runs["filtered, no overlap"] = SafetyFilter(env, boundary, solver="daqp",
                                                        margin=margin, overlap=False)
        row = _paired(env, episodes, seed, runs, progress)
        row["overlap"] = filt.overlap
        row["steps_per_s_ratio"] = (row["filtered"]["steps_per_s"]
                                    / row["unfiltered"]["steps_per_s"])
        if filt.overlap:
            row["steps_per_s_ratio_no_overlap"] = (row["filtered, no overlap"]["steps_per_s"]
                                                   / row["unfiltered"]["steps_per_s"])
        row["filter_ms"] = {"default": row["filtered"]["filter_median_ms"]}
        for name in SOLVERS:  # every step through the QP, to compare the back ends
            other = SafetyFilter(env, boundary, solver=name, margin=margin,
                                 skip_inactive=False, overlap=False)
            row["filter_ms"][f"{name} QP"] = _episodes(env, timing_episodes, seed,
                                                       other)["filter_median_ms"]
        row["collision_step_ratio"] = _ratio(row)
        # a policy that holds one action drives the joints to their limits, as trained
        # deterministic policies do: the corners of the joint box (collisions only)
        row["constant_action"] = _paired(env, episodes, seed,
                                         {"unfiltered": None, "filtered": filt}, progress,
                                         constant=True)
        row["constant_action"]["collision_step_ratio"] = _ratio(row["constant_action"])
        report["envs"][env_id] = row
        env.close()
    return emit(report, print_table, out, plot, _plot)


def _ratio(row: dict) -> float | None:
    """Unfiltered over filtered collision steps; None when the filtered run had none."""
    u, f = (row[k]["collision_steps_per_episode"] for k in ("unfiltered", "filtered"))
    return u / f if f > 0 else None


def print_table(report: dict) -> None:
    print(f"\nSafety filter, random policy, {report['episodes']} episodes per env "
          f"(collisions: PyBullet self-contacts)")
    print(f"{'env':<32}{'run':<12}{'coll. steps/ep':>15}{'eps w/ coll.':>14}"
          f"{'steps/s':>10}{'fallbacks':>11}")
    for env_id, row in report["envs"].items():
        for run_name in ("unfiltered", "filtered"):
            r = row[run_name]
            print(f"{env_id:<32}{run_name:<12}{r['collision_steps_per_episode']:>15.3f}"
                  f"{100 * r['episodes_with_collision']:>13.1f}%{r['steps_per_s']:>10.0f}"
                  f"{r.get('fallbacks', ''):>11}")
        ms = ", ".join(f"{k} {v:.3f} ms" for k, v in row["filter_ms"].items())
        ratio = row["collision_step_ratio"]
        fewer = (f"{ratio:.1f}x fewer collision steps" if ratio is not None
                 else "no collision step with the filter")
        print(f"{'':<32}filter per step (median): {ms}; {fewer}")
        print(f"{'':<32}steps/s filtered / unfiltered: "
              f"{100 * row['steps_per_s_ratio']:.1f} % (episodes alternating); the "
              f"filter's mean step {row['filtered']['filter_mean_ms']:.3f} ms")
        if "filtered, no overlap" in row:
            r = row["filtered, no overlap"]
            print(f"{'':<32}without the overlap: {r['steps_per_s']:.0f} steps/s "
                  f"({100 * row['steps_per_s_ratio_no_overlap']:.1f} %), the filter's "
                  f"median step {r['filter_median_ms']:.3f} ms")
        c = row["constant_action"]
        ratio = c["collision_step_ratio"]
        print(f"{'':<32}constant-action policy: collision steps per episode "
              f"{c['unfiltered']['collision_steps_per_episode']:.2f} unfiltered, "
              f"{c['filtered']['collision_steps_per_episode']:.2f} filtered ("
              + (f"{ratio:.1f}x fewer" if ratio is not None else "none") + "), episodes "
              f"with a collision {100 * c['unfiltered']['episodes_with_collision']:.0f} % / "
              f"{100 * c['filtered']['episodes_with_collision']:.0f} %")


def _plot(report: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = list(report["envs"])
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    x = np.arange(len(envs))
    for k, (key, label) in enumerate((("collision_steps_per_episode",
                                       "self-collision steps per episode"),
                                      ("episodes_with_collision",
                                       "share of episodes with a collision"))):
        for j, run_name in enumerate(("unfiltered", "filtered")):
            axes[k].bar(x + (j - 0.5) * 0.4, [report["envs"][e][run_name][key] for e in envs],
                        0.4, label=run_name)
        axes[k].set_xticks(x, [e.split("/")[1] for e in envs], fontsize=8)
        axes[k].set_title(label, fontsize=10)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Random policy, {report['episodes']} episodes per env", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
