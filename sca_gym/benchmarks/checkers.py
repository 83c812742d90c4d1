"""``sca-gym bench checkers``: learned Gamma against mesh and PyBullet checking.

On the same uniform random whole-body postures, in one process, it times

* learned Gamma (+ gradient) of all ten submodels: numpy and numba (float64 and
  float32) single postures (backend "numba" runs the native C kernel where it is built;
  then the numba-loop kernel, its fallback, is timed beside it); numpy (both dtypes),
  numba float32 (Gamma alone in the native batch kernel) and torch batches on CPU, and
  torch on CUDA when present;
* :class:`MeshChecker` exact (every pair's mesh distance) and cascade (exact labels);
* PyBullet ``getClosestPoints`` over the same link pairs (:class:`BulletChecker`);

and scores each one's collided/free labels per submodel against the exact checker
(collided: distance below the models' margin; learned: Gamma < 0). Results: a table,
JSON and a PNG bar chart of per-posture time with ratios to the exact checker.
"""

from __future__ import annotations

import platform
import time

import numpy as np

from ..boundary import Boundary
from ..boundary.compiled import kernels as gamma_kernels
from ..bullet_checker import BulletChecker
from ..io import save_figure, write_json
from ..mesh_checker import MeshChecker
from ..robot import ICub
from .timing import per_posture


def _repeat_single(fns: dict, repeats: int = 20) -> dict:
    """Per-call times of each ``fn`` over its postures, ``{name: (fn, q)}``, repeated
    (sub-millisecond calls), the functions taking turns posture by posture so that all
    of them see the same phases of this shared machine's speed."""
    for fn, q in fns.values():
        fn(q[0])
    times = {name: [] for name in fns}
    for _ in range(repeats):
        for i in range(len(next(iter(fns.values()))[1])):
            for name, (fn, q) in fns.items():
                t = time.perf_counter()
                fn(q[i])
                times[name].append(time.perf_counter() - t)
    return {name: np.array(t) for name, t in times.items()}


def _warm_loop(fn, q, rounds: int = 50) -> float:
    """Median over ``rounds`` of the mean time per call of ``fn`` on every posture of
    ``q`` in a row (the single calls take microseconds, near the timer's resolution)."""
    for x in q[:10]:
        fn(x)
    means = []
    for _ in range(rounds):
        t = time.perf_counter()
        for x in q:
            fn(x)
        means.append((time.perf_counter() - t) / len(q))
    return float(np.median(means))


def _throughput(fn, q, repeats: int = 3) -> float:
    """Postures per second of a batch call (best of ``repeats``)."""
    fn(q[:1000])
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn(q)
        best = min(best, time.perf_counter() - t)
    return len(q) / best


def _score(collided_true: np.ndarray, collided_pred: np.ndarray) -> dict:
    wrong_free = collided_true & ~collided_pred
    return {"label_accuracy": float(np.mean(collided_true == collided_pred)),
            "false_free_rate": float(wrong_free.sum() / max(collided_true.sum(), 1)),
            "whole_body_accuracy": float(np.mean(collided_true.any(1) == collided_pred.any(1)))}


def run(robot: ICub, postures: int = 100, batch: int = 200_000, seed: int = 0,
        models: str = "icub_v2_5", margin: str = "1cm", out: str | None = None,
        plot: str | None = None) -> int:
    import torch

    rng = np.random.default_rng(seed)
    q = robot.sample(postures, rng)
    qb = robot.sample(batch, rng)
    boundary = Boundary.load(models, margin, robot, backend="numpy")  # the numpy rows
    threshold = boundary.margin
    rows: dict[str, dict] = {}

    exact = MeshChecker(robot, cascade=False)
    d_exact, t = per_posture(exact.distances, q, "mesh exact")
    truth = d_exact < threshold
    rows["mesh exact"] = {"per_posture_s": float(np.median(t)), **_score(truth, truth)}
    cascade = MeshChecker(robot)
    lab, t = per_posture(lambda x: cascade.labels(x, collided=threshold,
                                                   near=max(threshold, cascade.cutoff)),
                          q, "mesh cascade")
    rows["mesh cascade"] = {"per_posture_s": float(np.median(t)), **_score(truth, lab == 0)}
    bullet = BulletChecker(robot)
    d, t = per_posture(bullet.distances, q, "pybullet")
    rows["pybullet getClosestPoints"] = {"per_posture_s": float(np.median(t)),
                                        **_score(truth, d < threshold)}
    bullet.close()

    learned = boundary.gamma(q) < 0
    score = _score(truth, learned)
    numba = Boundary.load(models, margin, robot, backend="native")
    numba32 = Boundary.load(models, margin, robot, backend="native", dtype=np.float32)
    q32 = q.astype(np.float32)
    single_fns = {
        "learned numpy single (Gamma+grad)": (boundary.gamma_and_grad, q),
        "learned numba single (Gamma+grad)": (numba.gamma_and_grad, q),
        "learned numba single float32 (Gamma+grad)": (numba32.gamma_and_grad, q32)}
    compiled = gamma_kernels()
    # backend "numba" runs the C kernel; its fallback too (networks on joints alone: the
    # numba loops have no points stage)
    if "single_native" in compiled and numba32.stage is None:
        loops, (params, ints) = compiled["single_numba"], numba32.packed
        single_fns["learned numba single float32, numba-loop kernel"] = (
            lambda x: loops(x, params, ints, True), q32)
    singles = _repeat_single(single_fns)
    for name, t in singles.items():
        rows[name] = {"per_posture_s": float(np.median(t)), **score}
    # The same float32 call back to back, as in an inner loop that does little else
    # (the turns above may leave its weights out of cache).
    rows["learned numba single float32, warm loop"] = {  # Gamma+grad
        "per_posture_s": _warm_loop(numba32.gamma_and_grad, q32), **score}
    qb32 = qb.astype(np.float32)
    batches = [("numpy batch", boundary, qb),
               ("numpy batch float32", Boundary.load(models, margin, robot, backend="numpy",
                                                     dtype=np.float32), qb32)]
    batches.append(("torch batch cpu float32",
                    Boundary.load(models, margin, robot, backend="torch", dtype=np.float32),
                    qb32))
    # Gamma alone in the native batch kernel (its gradients: numpy)
    batches.append(("numba batch float32", numba32, qb32))
    for name, b, data in batches:
        g = _throughput(b.gamma, data)
        gg = _throughput(b.gamma_and_grad, data)
        rows[f"learned {name}"] = {"per_posture_s": 1 / g, "postures_per_s": g,
                                   "postures_per_s_with_grad": gg, **score}
    if torch.cuda.is_available():
        b = Boundary.load(models, margin, robot, backend="torch", device="cuda",
                          dtype=np.float32)
        data = torch.as_tensor(qb, device="cuda", dtype=torch.float32)

        def sync(fn):
            def call(x):
                r = fn(x)
                torch.cuda.synchronize()
                return r
            return call

        g = _throughput(sync(b.gamma), data)
        gg = _throughput(sync(b.gamma_and_grad), data)
        rows["learned torch batch cuda"] = {"per_posture_s": 1 / g, "postures_per_s": g,
                                            "postures_per_s_with_grad": gg, **score}

    base = rows["mesh exact"]["per_posture_s"]
    for r in rows.values():
        r["speedup_vs_exact"] = base / r["per_posture_s"]
    print(f"{postures} uniform whole-body postures (seed {seed}); batches of {batch}; "
          f"collided = distance < {threshold} m; {platform.processor() or platform.machine()}")
    print(f"{'checker':<50}{'per posture':>13}{'vs exact':>10}{'label acc':>11}"
          f"{'false free':>12}{'batch /s':>12}{'+grad /s':>12}")
    for name, r in rows.items():
        t = r["per_posture_s"]
        shown = f"{t * 1e6:.2f} us" if t < 1e-3 else f"{t * 1e3:.2f} ms"
        print(f"{name:<50}{shown:>13}{r['speedup_vs_exact']:>9.0f}x"
              f"{r['label_accuracy']:>11.4f}{r['false_free_rate']:>12.4f}"
              f"{r.get('postures_per_s', float('nan')):>12.3g}"
              f"{r.get('postures_per_s_with_grad', float('nan')):>12.3g}")
    report = {"postures": postures, "batch": batch, "seed": seed, "margin_m": threshold,
              "models": boundary.folder, "collided_share": float(truth.mean()),
              "checkers": rows}
    if out:
        write_json(report, out)
    if plot:
        _plot(rows, plot)
    return 0


def _plot(rows: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(rows)
    times = [rows[n]["per_posture_s"] for n in names]
    fig, ax = plt.subplots(figsize=(9, 0.5 * len(names) + 1.5))
    colors = ["tab:gray" if n.startswith(("mesh", "pybullet")) else "tab:blue" for n in names]
    ax.barh(names, times, color=colors)
    ax.set_xscale("log")
    ax.invert_yaxis()
    ax.set_xlabel("time per whole-body posture [s] (batch: 1 / throughput)")
    for i, n in enumerate(names):
        ax.text(times[i], i, f"  {rows[n]['speedup_vs_exact']:.0f}x, acc "
                f"{rows[n]['label_accuracy']:.3f}", va="center", fontsize=8)
    ax.set_title("Self-collision checkers: time and label accuracy vs exact mesh distance")
    fig.tight_layout()
    save_figure(fig, path)
