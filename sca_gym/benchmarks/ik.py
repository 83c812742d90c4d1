"""``sca-gym bench ik``: the paper's pick-up benchmark (Table III) on our iCub.

For each of ``trials`` boxes (seeded, :func:`sca_gym.ik.pickup.sample_boxes`) every
method solves the IK from the same standing configuration:

* ``none-15``: no self-collision avoidance, 15 iterations;
* ``learned-15``: the learned rows of eq. (6) (shipped Gamma), each step checked at the
  posture it reaches (:class:`~sca_gym.ik.LearnedCollision`'s default), 15 iterations;
* ``learned-15-rows``: the rows of eq. (6) alone, as in the paper (no check);
* ``jacobian-15`` / ``jacobian-30``: the repulsion baseline of eq. (7), 15 / 30 it.

and the final posture is checked by the exact :class:`MeshChecker` over all checked
pairs with no margin (contact: mesh distance 0). Reported per method: collision rate
r_c, mean hand error d = (|e_l| + |e_r|) / 2, median IK time per back end (all back
ends run the same boxes side by side on the first ``timing_trials`` boxes; the default
back end runs every box; "warm": on those first boxes the default back end solves each
box a second time at once, so that the time is the IK's own and not that of a cache
emptied by the mesh checks and the repulsion baseline's FCL queries run in between),
QP failures. Outputs: table, JSON, PNG chart, and two
posture pictures (a no-SCA collision and the learned result for the same box).
"""

from __future__ import annotations

import os
import platform

import numpy as np
from tqdm import tqdm

from ..boundary import Boundary
from ..boundary.boundary import models_label
from ..ik import DifferentialIK, LearnedCollision, NoCollision, RepulsionCollision, pickup
from ..io import save_figure
from ..mesh_checker import MeshChecker
from ..qp import SOLVERS
from ..robot import ICub
from ..sim import ICubSim, save_posture_png
from .timing import emit

CONTACT = 1e-6  # m: FCL reports 0 for touching or interpenetrating meshes
PAPER = {"none-15": (63.26, 6.56, 3.41), "learned-15": (4.86, 5.78, 3.61),
         "learned-15-rows": (4.86, 5.78, 3.61), "jacobian-15": (14.52, 7.68, 15.02),
         "jacobian-30": (7.74, 5.69, 29.14)}


def methods(robot: ICub, boundary: Boundary, margin: float = 0.0) -> dict:
    """Method name -> (collision strategy, iterations)."""
    learned = LearnedCollision(boundary, margin=margin)
    rows_only = LearnedCollision(boundary, margin=margin, trial_rows=0)
    repulsion = RepulsionCollision(robot)
    return {"none-15": (NoCollision(), 15), "learned-15": (learned, 15),
            "learned-15-rows": (rows_only, 15), "jacobian-15": (repulsion, 15),
            "jacobian-30": (repulsion, 30)}


def run(robot: ICub, trials: int = 1000, seed: int = 0, solver: str = "daqp",
        timing_trials: int = 50, models: str = "icub_v2_5", model_margin: str = "1cm",
        gamma_margin: float = 0.0, box_range=pickup.BOX_RANGE,
        damping: float = pickup.DAMPING, out: str | None = None, plot: str | None = None,
        pictures: str | None = None, progress: bool = True) -> dict:
    """Run the benchmark; returns the report (also written to ``out`` as JSON)."""
    boundary = Boundary.load(models, model_margin, robot=robot, backend="native",
                             dtype=np.float32)  # LearnedCollision's default evaluator
    table = methods(robot, boundary, gamma_margin)
    solvers = [solver] + [s for s in SOLVERS if s != solver]
    iks = {(m, s): DifferentialIK(robot, strategy, solver=s, damping=damping, iterations=it)
           for m, (strategy, it) in table.items() for s in solvers}
    checker = MeshChecker(robot)
    q0 = pickup.standing_configuration(robot)
    boxes = pickup.sample_boxes(trials, seed, box_range)
    rows = {m: {"collided": [], "d": [], "seconds": {s: [] for s in solvers},
                "warm": [], "failures": {s: 0 for s in solvers}} for m in table}
    example = None
    for i, box in enumerate(tqdm(boxes, desc="bench ik", unit="box", disable=not progress)):
        tasks = pickup.pickup_tasks(robot, q0, box)
        finals = {}
        for m in table:
            for s in solvers if i < timing_trials else [solver]:
                result = iks[m, s].solve(q0, tasks)
                rows[m]["seconds"][s].append(result.seconds)
                rows[m]["failures"][s] += int(not result.ok)
                if s == solver:
                    finals[m] = result
            if i < timing_trials:  # the same solve again at once: caches warm
                rows[m]["warm"].append(iks[m, solver].solve(q0, tasks).seconds)
            r = finals[m]
            rows[m]["collided"].append(bool(checker.in_collision(r.joints, CONTACT)))
            rows[m]["d"].append(pickup.hand_error(r.errors))
        if example is None and rows["none-15"]["collided"][-1] and not rows[
                "learned-15"]["collided"][-1]:
            example = (i, box, finals["none-15"].q, finals["learned-15"].q)

    report = {"benchmark": "ik pick-up (paper Table III)", "robot_model": robot.model_name,
              "trials": trials, "seed": seed, "box_range_m": [list(r) for r in box_range],
              "damping": damping,
              "default_solver": solver, "timing_trials": min(timing_trials, trials),
              "models": models_label(models, model_margin), "gamma_margin": gamma_margin,
              "contact_threshold_m": CONTACT, "machine": platform.processor() or
              platform.machine(), "methods": {}}
    for m, row in rows.items():
        col = np.array(row["collided"])
        report["methods"][m] = {
            "r_c": float(col.mean()), "r_c_collided": int(col.sum()),
            "d_cm": float(np.mean(row["d"]) * 100), "d_cm_std": float(np.std(row["d"]) * 100),
            "median_ms": {s: float(np.median(t) * 1e3) for s, t in row["seconds"].items()},
            "median_ms_warm": float(np.median(row["warm"]) * 1e3),
            "qp_failures": row["failures"], "paper_r_c_d_ms": PAPER[m]}
    base = report["methods"]["none-15"]["median_ms"][solver]
    report["learned_over_none_time"] = report["methods"]["learned-15"]["median_ms"][
        solver] / base
    report["learned_over_none_time_warm"] = (
        report["methods"]["learned-15"]["median_ms_warm"]
        / report["methods"]["none-15"]["median_ms_warm"])
    if pictures and example is not None:
        os.makedirs(pictures, exist_ok=True)
        i, box, q_none, q_learned = example
        sim = ICubSim(robot)
        try:
            paths = []
            for label, q in (("none", q_none), ("learned", q_learned)):
                links = checker.collided_links(q[7:], CONTACT)
                title = (f"box {i} at {np.round(box, 3).tolist()} m: {label} SCA, "
                         + (f"collided: {', '.join(links)}" if links else "collision-free"))
                path = os.path.join(pictures, f"ik_box{i}_{label}.png")
                paths.append(save_posture_png(path, q, links, robot, title, sim=sim,
                                              box=(box, pickup.BOX_HALF_EXTENTS)))
        finally:
            sim.close()
        report["pictures"] = paths
    return emit(report, print_table, out, plot, _plot)


def print_table(report: dict) -> None:
    solvers = list(next(iter(report["methods"].values()))["median_ms"])
    print(f"\nPick-up IK benchmark, {report['trials']} boxes (seed {report['seed']}); "
          f"collision = exact mesh contact; times: median per IK call [ms]")
    warm = f"{report['default_solver']} warm"
    head = f"{'method':<16}{'r_c [%]':>9}{'d [cm]':>8}" + "".join(
        f"{s + ' ms':>13}" for s in solvers) + f"{warm:>13}{'QP fails':>12}   " \
        "paper (r_c, d, ms)"
    print(head)
    for m, row in report["methods"].items():
        print(f"{m:<16}{row['r_c'] * 100:>9.2f}{row['d_cm']:>8.2f}"
              + "".join(f"{row['median_ms'][s]:>13.3f}" for s in solvers)
              + f"{row['median_ms_warm']:>13.3f}"
              + f"{'/'.join(str(v) for v in row['qp_failures'].values()):>12}   "
              f"{row['paper_r_c_d_ms']}")
    print(f"learned / none IK time ({report['default_solver']}): "
          f"{report['learned_over_none_time']:.3f}; warm (each solve repeated at once, "
          f"first {report['timing_trials']} boxes): "
          f"{report['learned_over_none_time_warm']:.3f}")
    for path in report.get("pictures", []):
        print(f"picture: {path}")


def _plot(report: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(report["methods"])
    rows = [report["methods"][n] for n in names]
    solver = report["default_solver"]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.5))
    values = ([r["r_c"] * 100 for r in rows], [r["d_cm"] for r in rows],
              [r["median_ms"][solver] for r in rows])
    paper = ([r["paper_r_c_d_ms"][k] for r in rows] for k in range(3))
    labels = ("collision rate r_c [%]", "hand error d [cm]", f"IK time [ms] ({solver})")
    x = np.arange(len(names))
    for ax, v, p, label in zip(axes, values, paper, labels, strict=True):
        ax.bar(x - 0.2, v, 0.4, label="ours")
        ax.bar(x + 0.2, list(p), 0.4, label="paper", color="tab:gray")
        ax.set_xticks(x, names, rotation=20, fontsize=8)
        ax.set_title(label, fontsize=10)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Pick-up IK, {report['trials']} boxes", fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
