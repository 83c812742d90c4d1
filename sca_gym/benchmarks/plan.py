"""``sca-gym bench plan``: OMPL planners with the learned checker vs exact meshes.

For every committed query (:mod:`sca_gym.planners.queries`) and every configuration

* ``learned``: :class:`LearnedValidityChecker` + certified Lipschitz motion checks,
  planners RRTConnect, RRT, PRM, BITstar and PyRRTConnect (uniform samples);
* ``learned-guided``: the same checker with gradient-guided sampling: PRM through the
  guided ``ValidStateSampler`` and GuidedRRTConnect (the ``ob.Planner`` route);
* ``mesh``: :class:`MeshValidityChecker` + OMPL's discrete motion check, RRTConnect and
  PRM (the others are too slow on meshes for the budget);
* ``hybrid``: :class:`HybridValidityChecker` (Gamma outside a calibrated band, meshes
  inside) with certified-then-exact motions, RRTConnect;

A query whose start or goal a checker refuses is recorded as refused for it (the
learned checker refuses some near-contact postures the meshes call free).

``ompl.tools.Benchmark`` runs each planner ``runs`` times with a time budget and writes
its log (``ompl_benchmark_statistics`` turns it into a Planner Arena database). A
post-run event keeps every solution path; each is verified with the exact meshes at
fine resolution (:func:`verify_path`), and failed learned paths are repaired by
re-planning with a larger margin (:func:`plan_verified`). Reported: OMPL's solve time
(its log's ``time``) and simplification time (``simplification time``) apart, read back
from the logs of the same runs (:mod:`.ompl_log`), success, path length, share of truly
collision-free paths (before and after repair), sampler calls; JSON, PNG, and the logs.
The mesh/learned ratio is on solve time.
"""

from __future__ import annotations

import os
import time

import numpy as np
from tqdm import tqdm

from ..io import save_figure, write_json
from ..mesh_checker import MeshChecker
from ..robot import ICub
from ..silence import silenced
from .ompl_log import read_log

CONFIGS = {
    "learned": ("RRTConnect", "RRT", "PRM", "BITstar", "PyRRTConnect"),
    "learned-guided": ("PRM", "GuidedRRTConnect"),
    "mesh": ("RRTConnect", "PRM"),
    "hybrid": ("RRTConnect",),
}


def _run_config(problem, validity, planners, query, runs, time_limit, guided, seed):
    """One ompl.tools.Benchmark over ``planners``; returns (benchmark, per-run records)."""
    from ompl import tools as ot

    from sca_gym.planners.planning import _allocator, _learned, make_planner
    from sca_gym.planners.sampling import GradientGuidedSampler

    start = problem.reduce(np.array(query["start"]))
    goal = problem.reduce(np.array(query["goal"]))
    ss = problem.simple_setup(validity)
    si = ss.getSpaceInformation()
    ss.setStartAndGoalStates(problem.to_state(start), problem.to_state(goal))
    samplers = {}
    if guided:
        sampler = GradientGuidedSampler(_learned(validity, problem), seed=seed)
        allocator = _allocator(sampler)
        problem._keep.append(allocator)
        si.setValidStateSamplerAllocator(allocator)
        samplers["PRM"] = sampler
    bench = ot.Benchmark(ss, f"{query['name']}-{validity.name}{'-guided' if guided else ''}")
    for name in planners:
        sampler = None
        if name in ("GuidedRRTConnect", "PyRRTConnect"):
            sampler = GradientGuidedSampler(_learned(validity, problem),
                                            guided=name == "GuidedRRTConnect", seed=seed)
            samplers[name] = sampler
        planner = make_planner(name, si, problem, validity, sampler)
        problem._keep.append(planner)
        bench.addPlanner(planner)
    records: list[dict] = []
    clock = {"t": 0.0, "calls": 0}

    def pre(planner):
        clock["t"] = time.perf_counter()
        s = samplers.get(planner.getName())
        clock["calls"] = s.calls if s else 0

    def post(planner, run):
        seconds = time.perf_counter() - clock["t"]
        pdef = planner.getProblemDefinition()
        solved = bool(pdef.hasExactSolution())
        path = problem.path_array(pdef.getSolutionPath()) if solved else None
        s = samplers.get(planner.getName())
        records.append({"planner": planner.getName(), "solved": solved,
                        "wall_seconds": seconds,
                        "path": path, "sampler_calls": (s.calls - clock["calls"]) if s else 0})

    bench.setPreRunEvent(pre)
    bench.setPostRunEvent(post)
    request = ot.Request(time_limit, 4096.0, runs, 0.05, False, False, True)
    with silenced():
        bench.benchmark(request)
    problem._keep += [ss, bench, pre, post]
    return bench, records


# OMPL's BIT* renames itself kBITstar at setup when it uses k-nearest neighbours (its
# default): one row per configured planner, as for the queries refused before setup
_RENAMED = {"kBITstar": "BITstar"}


def run(robot: ICub | None = None, runs: int = 3, time_limit: float = 10.0,
        mesh_time_limit: float = 30.0, queries: str | None = None, names=None,
        seed: int = 0, resolution: float = 0.01, out_dir: str = "results/bench/plan",
        progress: bool = True, configs=None, models: str = "icub_v2_5") -> dict:
    """Run the benchmark; writes ``out_dir``/{plan.json, plan.png, *.log}. The learned
    and hybrid checkers use the 1 cm set of ``models`` (a shipped model set's name or
    a model folder)."""
    from ompl import util as ou

    from sca_gym.boundary import Boundary
    from sca_gym.planners import (
        HybridValidity,
        JointSpaceProblem,
        LearnedValidity,
        MeshValidity,
        plan_verified,
        seed_ompl,
        verify_path,
    )
    from sca_gym.planners.queries import load_queries

    robot = robot or ICub()
    seed_ompl(seed)
    ou.setLogLevel(ou.LOG_WARN)  # OMPL's per-solve "Info" lines would drown the table
    data = load_queries(queries)
    chosen = [q for q in data["queries"] if names is None or q["name"] in names]
    if not chosen:
        raise ValueError(f"no query named {names}; committed: "
                         f"{[q['name'] for q in data['queries']]}")
    checker = MeshChecker(robot)
    os.makedirs(out_dir, exist_ok=True)
    configs = list(CONFIGS) if configs is None else list(configs)
    unknown = set(configs) - set(CONFIGS)
    if unknown:
        raise ValueError(f"unknown configurations {sorted(unknown)}; of {list(CONFIGS)}")
    # the learned and hybrid checkers' networks (none to load for mesh checking alone)
    boundary = (Boundary.load(models, "1cm", robot, backend="native")
                if set(configs) - {"mesh"} else None)
    settings = {"models": models, "runs": runs, "time_limit": time_limit,
                "mesh_time_limit": mesh_time_limit, "seed": seed, "resolution": resolution,
                "queries": data["queries"]}
    partial_path = os.path.join(out_dir, "partial.json")
    done = _resume(partial_path, settings)
    rows = [r for rs in done.values() for r in rs]
    logs = [os.path.join(out_dir, f"{key}.log") for key in done]
    jobs = [(q, c) for q in chosen for c in configs if f"{q['name']}-{c}" not in done]
    if done:
        print(f"resuming: {len(done)} query/config pairs already done in {partial_path}")
    for query, config in tqdm(jobs, desc="bench plan", disable=not progress):
        problem = JointSpaceProblem(robot, query["preset"])
        validity = (MeshValidity(problem, checker) if config == "mesh"
                    else HybridValidity(problem, boundary, checker=checker)
                    if config == "hybrid" else LearnedValidity(problem, boundary))
        budget = mesh_time_limit if config == "mesh" else time_limit
        key = f"{query['name']}-{config}"
        ends = [problem.reduce(np.array(query[k])) for k in ("start", "goal")]
        if not all(validity.valid(x) for x in ends):
            # the checker refuses the query (OMPL would return "invalid start/goal")
            done[key] = [{"planner": name, "solved": False, "refused": True,
                          "wall_seconds": 0.0, "solve_time": 0.0, "simplification_time": 0.0,
                          "sampler_calls": 0, "query": query["name"],
                          "preset": query["preset"], "config": config, "length": None}
                         for name in CONFIGS[config] for _ in range(runs)]
            rows += done[key]
            write_json({"settings": settings, "done": done}, partial_path)
            continue
        bench, records = _run_config(problem, validity, CONFIGS[config], query, runs, budget,
                                     config.endswith("guided"), seed)
        log = os.path.join(out_dir, f"{key}.log")
        bench.saveResultsToFile(log)
        logs.append(log)
        _add_ompl_times(records, read_log(log))
        done[key] = []
        for rec in records:
            rec["ompl_planner"] = rec["planner"]  # the name in the OMPL log
            rec["planner"] = _RENAMED.get(rec["planner"], rec["planner"])
            path = rec.pop("path")
            rec.update(query=query["name"], preset=query["preset"], config=config, refused=False,
                       length=float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
                       if path is not None else None)
            if path is not None:
                v = verify_path(path, checker, resolution, problem.submodels())
                rec["collision_free"] = v.valid
                rec["repaired_collision_free"] = v.valid
                if not v.valid and config.startswith("learned"):
                    repaired = plan_verified(problem, query["start"], query["goal"], checker,
                                             margin=validity.margin + 2.0,
                                             planner=rec["planner"] if rec["planner"] in (
                                                 "RRTConnect", "RRT", "PRM") else "RRTConnect",
                                             time_limit=budget, resolution=resolution)
                    rec["repaired_collision_free"] = repaired.valid
                    rec["repair_margins"] = repaired.margins
                    rec["repair_segments"] = repaired.segment_repairs
                    rec["repair_stopped"] = repaired.stopped
            rows.append(rec)
            done[key].append(rec)
        write_json({"settings": settings, "done": done}, partial_path)  # resumable
    report = _summarise(rows, chosen, runs, time_limit, mesh_time_limit, resolution, logs)
    report["models"] = None if boundary is None else os.path.relpath(boundary.folder)
    report["runs_detail"] = rows
    write_json(report, os.path.join(out_dir, "plan.json"))
    _plot(report, os.path.join(out_dir, "plan.png"))
    print_table(report)
    return report


def _add_ompl_times(records: list[dict], log: dict[str, list[dict]]) -> None:
    """Each record's OMPL ``time`` and ``simplification time`` from the log of its runs
    (records and log rows are both in run order per planner)."""
    seen: dict[str, int] = {}
    for rec in records:
        k = seen[rec["planner"]] = seen.get(rec["planner"], -1) + 1
        row = log[rec["planner"]][k]
        rec["solve_time"] = float(row["time"])
        rec["simplification_time"] = float(row.get("simplification time", 0.0))


def _resume(path: str, settings: dict) -> dict:
    """Records of the query/config pairs a previous run with the same settings
    finished (written after each pair), or nothing."""
    import json

    if not os.path.exists(path):
        return {}
    try:
        with open(path) as fh:
            data = json.load(fh)
    except (OSError, json.JSONDecodeError):
        print(f"ignoring unreadable {path}; starting over")
        return {}
    if data.get("settings") != json.loads(json.dumps(settings)):
        print(f"{path} was written with other settings; starting over")
        return {}
    return data.get("done", {})


def _summarise(rows, queries, runs, time_limit, mesh_time_limit, resolution, logs) -> dict:
    groups: dict[str, dict] = {}
    for r in rows:
        g = groups.setdefault(f"{r['config']}/{r['planner']}", {"runs": []})
        g["runs"].append(r)
    summary = {}
    for key, g in groups.items():
        rs = g["runs"]
        solved = [r for r in rs if r["solved"]]
        summary[key] = {
            "runs": len(rs), "success": len(solved) / len(rs),
            "refused": float(np.mean([r.get("refused", False) for r in rs])),
            "median_solve_s": float(np.median([r["solve_time"] for r in rs])),
            "median_simplification_s": float(np.median([r["simplification_time"]
                                                        for r in rs])),
            "median_total_s": float(np.median([r["solve_time"] + r["simplification_time"]
                                               for r in rs])),
            "median_solve_s_solved": float(np.median([r["solve_time"] for r in solved]))
            if solved else None,
            "median_length": float(np.median([r["length"] for r in solved])) if solved
            else None,
            "collision_free": float(np.mean([r["collision_free"] for r in solved]))
            if solved else None,
            "collision_free_after_repair": float(np.mean(
                [r["repaired_collision_free"] for r in solved])) if solved else None,
            "sampler_calls": int(sum(r["sampler_calls"] for r in rs))}
    ratio = None
    if "learned/RRTConnect" in summary and "mesh/RRTConnect" in summary:
        ratio = (summary["mesh/RRTConnect"]["median_solve_s"]
                 / summary["learned/RRTConnect"]["median_solve_s"])
    return {"benchmark": "joint-space planning, learned vs mesh checking",
            "queries": [q["name"] for q in queries], "runs": runs,
            "time_limit_s": time_limit, "mesh_time_limit_s": mesh_time_limit,
            "verify_resolution_rad": resolution, "logs": logs, "summary": summary,
            "rrtconnect_mesh_over_learned_time": ratio}


def print_table(report: dict) -> None:
    print(f"\nPlanning benchmark: {len(report['queries'])} queries x {report['runs']} runs; "
          f"budget {report['time_limit_s']:g} s learned, {report['mesh_time_limit_s']:g} s "
          "mesh; collision-free = exact meshes never touch along the path")
    print("times: OMPL's median solve time and simplification time (s) of the same runs")
    print(f"{'config/planner':<30}{'success':>9}{'refused':>9}{'solve s':>9}{'simplify s':>11}"
          f"{'length':>8}{'coll.-free':>11}{'repaired':>10}{'samples':>9}")
    def pct(v):
        return "-" if v is None else f"{100 * v:.0f}%"

    for key, s in report["summary"].items():
        length = "-" if s["median_length"] is None else f"{s['median_length']:.2f}"
        print(f"{key:<30}{100 * s['success']:>8.0f}%{100 * s['refused']:>8.0f}%"
              f"{s['median_solve_s']:>9.3f}"
              f"{s['median_simplification_s']:>11.3f}{length:>8}"
              f"{pct(s['collision_free']):>11}"
              f"{pct(s['collision_free_after_repair']):>10}{s['sampler_calls']:>9}")
    r = report["rrtconnect_mesh_over_learned_time"]
    if r is not None:
        print(f"RRTConnect median solve time, mesh / learned: {r:.1f}x")
    print(f"OMPL benchmark logs: {', '.join(report['logs'][:2])}, ... "
          "(ompl_benchmark_statistics LOG -d out.db)")


def _plot(report: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(report["summary"])
    s = [report["summary"][k] for k in keys]
    fig, axes = plt.subplots(1, 2, figsize=(11, 0.4 * len(keys) + 1.8))
    colors = ["tab:gray" if k.startswith("mesh") else "tab:green" if "guided" in k
              else "tab:blue" for k in keys]
    solve = np.array([x["median_solve_s"] for x in s])
    axes[0].barh(keys, solve, color=colors, label="solve (OMPL time)")
    axes[0].barh(keys, [x["median_simplification_s"] for x in s], left=solve,
                 color=colors, alpha=0.35, hatch="//", label="simplification")
    axes[0].set_xscale("log")
    positive = solve[solve > 0]
    if positive.size:  # the shortest solve bar must show on the log axis
        axes[0].set_xlim(left=0.3 * positive.min())
    axes[0].set_xlabel("median time [s]: solve, then simplification (OMPL's figures)")
    axes[0].legend(fontsize=8, loc="lower right")
    axes[1].barh(keys, [100 * (x["collision_free"] or 0) for x in s], color=colors)
    axes[1].set_xlabel("solution paths collision-free by exact meshes [%]")
    for ax in axes:
        ax.invert_yaxis()
    axes[1].set_yticks([])
    fig.suptitle(f"Planning, {len(report['queries'])} queries x {report['runs']} runs",
                 fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
