"""Learning curves of reinforcement-learning runs: success and cost against steps.

Reads the runs that ``examples/train.py`` writes, laid out as ``ROOT/SERIES/seedK/``
(``curve.json``: the periodic evaluations; ``eval.json``: the final one), e.g.
``results/rl/ppo/ICubReach-v0/seed0``. Per series and evaluation step it gives the
mean and the spread (min, max, standard deviation) over seeds of the success rate, the
collision steps per episode (PyBullet self-contacts, ``info["cost"]``) and the return.

With ``compare=(unfiltered, filtered)`` it also judges safe-RL parity at the final
evaluation: the filtered series' mean success is at least the unfiltered one's minus
``tolerance``, and its mean collision steps per episode are ``factor`` times lower.
"""

from __future__ import annotations

import glob
import json
import os

import numpy as np

METRICS = ("success_rate", "collision_steps_per_episode", "return")


def read_runs(root: str) -> dict[str, list[dict]]:
    """``{series: [{"seed", "curve", "final"}, ...]}`` for every ``root/*/seed*/``
    holding a ``curve.json``; the ``final`` evaluation is None while a run goes on."""
    series: dict[str, list[dict]] = {}
    for path in sorted(glob.glob(os.path.join(root, "*", "seed*", "curve.json"))):
        run = os.path.dirname(path)
        name = os.path.basename(os.path.dirname(run))
        with open(path) as fh:
            curve = json.load(fh)
        final_path = os.path.join(run, "eval.json")
        final = None
        if os.path.exists(final_path):
            with open(final_path) as fh:
                final = json.load(fh)["eval"]
        seed = os.path.basename(run)[len("seed"):]
        series.setdefault(name, []).append({"seed": seed, "curve": curve, "final": final})
    if not series:
        raise FileNotFoundError(f"no runs under {root!r}: expected {root}/SERIES/seedK/"
                                "curve.json, as examples/train.py --out writes")
    return series


def _spread(values: list[float]) -> dict:
    v = np.asarray(values, dtype=float)
    return {"mean": float(v.mean()), "std": float(v.std()), "min": float(v.min()),
            "max": float(v.max())}


def summarize(runs: list[dict]) -> dict:
    """Mean and spread over seeds, per evaluation step (steps every seed reached)."""
    steps = sorted(set.intersection(*({c["timesteps"] for c in r["curve"]} for r in runs)))
    # the final evaluation comes a rollout after the last periodic one (PPO: 200704
    # after 200000): one point, the final one
    steps = [t for t, nxt in zip(steps, [*steps[1:], None], strict=True)
             if nxt is None or nxt - t > 0.01 * steps[-1]]
    by_step = [{c["timesteps"]: c for c in r["curve"]} for r in runs]
    out = {"seeds": [r["seed"] for r in runs], "timesteps": steps}
    for metric in METRICS:
        out[metric] = [_spread([b[t][metric] for b in by_step]) for t in steps]
    finals = [r["final"] for r in runs if r["final"] is not None]
    out["final"] = None if not finals else {
        "seeds": len(finals), "episodes": finals[0]["episodes"],
        **{m: {**_spread([f[m] for f in finals]), "per_seed": [f[m] for f in finals]}
           for m in METRICS}}
    return out


def parity(summary: dict, unfiltered: str, filtered: str, tolerance: float = 0.05,
           factor: float = 50.0) -> dict:
    """The final evaluations of two series against the safe-RL parity target."""
    a, b = summary[unfiltered]["final"], summary[filtered]["final"]
    if a is None or b is None:
        missing = unfiltered if a is None else filtered
        raise ValueError(f"series {missing!r} has no finished run (no eval.json) yet")
    gap = b["success_rate"]["mean"] - a["success_rate"]["mean"]
    cost_a = a["collision_steps_per_episode"]["mean"]
    cost_b = b["collision_steps_per_episode"]["mean"]
    # None where the filtered runs had no collision step (JSON has no infinity)
    ratio = None if cost_b == 0 else cost_a / cost_b
    return {"unfiltered": unfiltered, "filtered": filtered,
            "seeds": [a["seeds"], b["seeds"]],
            "success_gap": gap, "success_ok": bool(gap >= -tolerance),
            "collision_ratio": ratio,
            "collision_ok": bool(cost_b == 0 or ratio >= factor),
            "tolerance": tolerance, "factor": factor}


def plot_curves(root: str, out: str, json_out: str | None = None,
                compare: tuple[str, str] | None = None) -> dict:
    """Draw success and collision steps against training steps (PNG ``out``); write
    the numbers to ``json_out``; returns them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = {name: summarize(runs) for name, runs in read_runs(root).items()}
    result = {"root": root, "series": summary}
    if compare:
        result["parity"] = parity(summary, *compare)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    panels = (("success_rate", "success rate"),
              ("collision_steps_per_episode", "collision steps per episode"))
    for ax, (metric, label) in zip(axes, panels, strict=True):
        for name, s in summary.items():
            t = np.asarray(s["timesteps"]) / 1000
            mean = [v["mean"] for v in s[metric]]
            line, = ax.plot(t, mean, marker="o", ms=3,
                            label=f"{name} ({len(s['seeds'])} seeds)")
            ax.fill_between(t, [v["min"] for v in s[metric]], [v["max"] for v in s[metric]],
                            color=line.get_color(), alpha=0.2)
        ax.set_xlabel("training steps (thousands)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[1].set_yscale("symlog", linthresh=0.1)
    axes[0].legend(fontsize=8)
    fig.suptitle("mean over seeds, band: min to max")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    if json_out:
        with open(json_out, "w") as fh:
            json.dump(result, fh, indent=1)
    return result
