"""Benchmarks (bench dataset|checkers|mesh|ik|env|widths|plan) and the planning
queries they use (plan-queries)."""

from __future__ import annotations

import argparse

import numpy as np

from .common import robot_of, shipped_or_results


def cmd_bench_dataset(args: argparse.Namespace) -> int:
    from ..benchmarks.dataset import run

    return run(robot_of(args), records=args.records, seed=args.seed, out=args.out)


def cmd_bench_checkers(args: argparse.Namespace) -> int:
    from ..benchmarks.checkers import run

    return run(robot_of(args), postures=args.postures, batch=args.batch, seed=args.seed,
               models=args.models, margin=args.margin, out=args.out, plot=args.plot)


def cmd_bench_mesh(args: argparse.Namespace) -> int:
    from ..benchmarks.mesh import run

    return run(robot_of(args), postures=args.postures, seed=args.seed, out=args.out)


def cmd_bench_ik(args: argparse.Namespace) -> int:
    from ..benchmarks.ik import run
    from ..ik.pickup import DAMPING

    box_range = pickup_range(args.box_range)
    damping = DAMPING if args.damping is None else args.damping
    run(robot_of(args), trials=args.trials, seed=args.seed, solver=args.solver,
        timing_trials=args.timing_trials, models=args.models, model_margin=args.margin,
        gamma_margin=args.gamma_margin, box_range=box_range, damping=damping,
        out=args.out, plot=args.plot, pictures=args.pictures, progress=not args.quiet)
    return 0


def pickup_range(values: list[float] | None):
    from ..ik.pickup import BOX_RANGE

    if values is None:
        return BOX_RANGE
    lo_hi = np.asarray(values, dtype=float).reshape(3, 2)
    if np.any(lo_hi[:, 0] > lo_hi[:, 1]):
        raise ValueError(f"--box-range wants x_lo x_hi y_lo y_hi z_lo z_hi, got {values}")
    return tuple(map(tuple, lo_hi))


def cmd_bench_widths(args: argparse.Namespace) -> int:
    from ..benchmarks.widths import run

    run(robot_of(args), postures=args.postures, rounds=args.rounds, seed=args.seed,
        out=args.out, models=tuple(args.models or ()))
    return 0


def cmd_bench_env(args: argparse.Namespace) -> int:
    from ..benchmarks.env import run

    run(episodes=args.episodes, seed=args.seed, timing_episodes=args.timing_episodes,
        margin=args.gamma_margin, models=args.models, model_margin=args.margin,
        out=args.out, plot=args.plot, progress=not args.quiet)
    return 0


def cmd_bench_plan(args: argparse.Namespace) -> int:
    from ..benchmarks.plan import run

    run(robot_of(args), runs=args.runs, time_limit=args.time, mesh_time_limit=args.mesh_time,
        queries=args.queries, names=args.query, seed=args.seed, resolution=args.resolution,
        out_dir=args.out_dir, progress=not args.quiet, configs=args.configs,
        models=args.models)
    return 0


def cmd_plan_queries(args: argparse.Namespace) -> int:
    from ..planners.queries import (
        generate_near_contact_queries,
        generate_queries,
        save_queries,
    )

    counts = dict(zip(("arms", "upper_body", "whole_body"), args.counts, strict=True))
    robot = robot_of(args)
    name = "near_contact_queries.json" if args.near_contact else "plan_queries.json"
    out = shipped_or_results(robot, args.out, name, args.replace_shipped)
    if args.near_contact:
        data = generate_near_contact_queries(robot, {k: v for k, v in counts.items() if v},
                                             seed=args.seed, progress=not args.quiet)
        for q in data["queries"]:
            print(f"{q['name']:<20} start {' - '.join(q['start_closest']['pair'])} "
                  f"{100 * q['start_closest']['distance_m']:.2f} cm, goal "
                  f"{' - '.join(q['goal_closest']['pair'])} "
                  f"{100 * q['goal_closest']['distance_m']:.2f} cm")
        save_queries(data, out)
        print(f"wrote {out}")
        return 0
    data = generate_queries(robot, counts, seed=args.seed,
                            min_blocked=args.min_blocked, progress=not args.quiet)
    save_queries(data, out)
    for q in data["queries"]:
        print(f"{q['name']:<14} straight line blocked {100 * q['straight_line_blocked']:5.1f} %"
              f"  ({q['draws']} draws)")
    print(f"wrote {out}")
    return 0


def register(sub) -> None:
    """Add this module's subcommands to the ``sca-gym`` parser's ``sub``."""
    bench = sub.add_parser("bench", help="benchmarks").add_subparsers(dest="bench",
                                                                      required=True)
    p = bench.add_parser("dataset", help="labelled samples per second per core")
    p.add_argument("--records", type=int, default=2000, help="records per submodel")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="write the results as JSON here")
    p.set_defaults(func=cmd_bench_dataset)
    p = bench.add_parser("checkers", help="learned Gamma vs mesh and PyBullet checking")
    p.add_argument("--postures", type=int, default=100, help="postures for per-posture times")
    p.add_argument("--batch", type=int, default=200_000, help="postures per batch call")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--models", default="icub_v2_5", help="shipped model set or folder")
    p.add_argument("--margin", default="1cm")
    p.add_argument("--out", help="write the results as JSON here")
    p.add_argument("--plot", help="write a PNG bar chart here")
    p.set_defaults(func=cmd_bench_checkers)
    p = bench.add_parser("mesh", help="cost of exact mesh labels: brute force vs cascade")
    p.add_argument("--postures", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="write the results as JSON here")
    p.set_defaults(func=cmd_bench_mesh)
    p = bench.add_parser("ik", help="pick-up IK benchmark, the paper's Table III")
    p.add_argument("--trials", type=int, default=1000, help="random boxes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--solver", default="daqp", choices=["daqp", "osqp", "proxsuite"],
                   help="QP back end for every box (the others are timed side by side)")
    p.add_argument("--timing-trials", type=int, default=50,
                   help="boxes on which every QP back end is timed")
    p.add_argument("--models", default="icub_v2_5", help="shipped model set or folder")
    p.add_argument("--margin", default="1cm", help="model set margin (1cm or 3cm)")
    p.add_argument("--gamma-margin", type=float, default=0.0,
                   help="learned rows keep Gamma >= this instead of >= 0")
    p.add_argument("--box-range", type=float, nargs=6, metavar="M",
                   help="box centre range x_lo x_hi y_lo y_hi z_lo z_hi (m, ground frame)")
    p.add_argument("--damping", type=float,
                   help="IK damping R = damping * I (default 0.02; the paper's code: 0.05)")
    p.add_argument("--out", help="write the results as JSON here")
    p.add_argument("--plot", help="write a PNG chart here")
    p.add_argument("--pictures", help="folder for the posture pictures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_bench_ik)
    p = bench.add_parser("env", help="safety filter on a random policy in the reach envs")
    p.add_argument("--episodes", type=int, default=100, help="episodes per env and run")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timing-episodes", type=int, default=5,
                   help="episodes on which the other QP back ends are timed")
    p.add_argument("--models", default="icub_v2_5", help="shipped model set or folder")
    p.add_argument("--margin", help="model set margin, 1cm or 3cm (default: the safe "
                   "envs' filter's, sca_gym.envs.safe.SAFE_FILTER)")
    p.add_argument("--gamma-margin", type=float,
                   help="the filter keeps every Gamma >= this (default: the safe envs' "
                   "filter's margins)")
    p.add_argument("--out", help="write the results as JSON here")
    p.add_argument("--plot", help="write a PNG chart here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_bench_env)
    p = bench.add_parser("widths", help="what wider networks cost on the native kernel")
    p.add_argument("--models", nargs="+", metavar="FOLDER", help="model folders timed "
                   "in the same rounds, with their batch throughput (e.g. the shipped "
                   "models/icub_v2_5/nn-1cm)")
    p.add_argument("--postures", type=int, default=64, help="postures per round")
    p.add_argument("--rounds", type=int, default=30, help="interleaved rounds")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="write the results as JSON here")
    p.set_defaults(func=cmd_bench_widths)
    p = bench.add_parser("plan", help="OMPL planners: learned checker vs exact meshes")
    p.add_argument("--runs", type=int, default=3, help="runs per planner and query")
    p.add_argument("--time", type=float, default=10.0, help="budget per run, learned (s)")
    p.add_argument("--mesh-time", type=float, default=30.0, help="budget per run, mesh (s)")
    p.add_argument("--queries", help="queries JSON (default: the committed ones)")
    p.add_argument("--query", nargs="*", help="only these query names")
    p.add_argument("--configs", nargs="+", choices=("learned", "learned-guided", "mesh",
                                                    "hybrid"),
                   help="checker configurations to run (default: all)")
    p.add_argument("--models", default="icub_v2_5", help="shipped model set or folder "
                   "(its 1 cm networks: the learned and hybrid checkers)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resolution", type=float, default=0.01,
                   help="path verification step (rad)")
    p.add_argument("--out-dir", default="results/bench/plan",
                   help="folder for plan.json, plan.png and the OMPL logs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_bench_plan)
    p = sub.add_parser("plan-queries", help="generate the planning benchmark's hard queries")
    p.add_argument("--counts", type=int, nargs=3, default=[4, 2, 2],
                   metavar=("ARMS", "UPPER", "WHOLE"), help="queries per preset")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--min-blocked", type=float, default=0.1,
                   help="least share of the straight line in collision")
    p.add_argument("--out", help="output JSON (default: results/plan_queries.json)")
    p.add_argument("--near-contact", action="store_true",
                   help="near-contact queries instead: start and goal 1-3 cm from the body "
                        "by the meshes, a hand or forearm in the closest pair (counts: "
                        "arms, upper body, whole body; e.g. --counts 6 4 0)")
    p.add_argument("--replace-shipped", action="store_true",
                   help="write over the shipped plan_queries.json / "
                        "near_contact_queries.json (without --out)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_plan_queries)
