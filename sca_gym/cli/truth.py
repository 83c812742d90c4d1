"""The robot and its ground truth: info, pairs, certify-pairs, symmetry, demo,
render-posture."""

from __future__ import annotations

import argparse
import os

import numpy as np

from .common import RESULTS, robot_of, save_report


def cmd_info(args: argparse.Namespace) -> int:
    from ..boundary import Boundary
    from ..collision_pairs import load_pairs
    from ..submodels import SUBMODELS

    robot = robot_of(args)
    print(robot.summary())
    print(f"Boundary.load(): {Boundary.load(robot=robot)!r}")
    pairs = load_pairs(robot)
    print(f"\n{'SM':>3}  {'dim':>3}  {'mirror of':>9}  {'pairs':>5}  checked links / features")
    for sm in SUBMODELS:
        mirror = str(sm.mirror_of) if sm.mirror_of else "-"
        print(f"{sm.number:>3}  {sm.dim:>3}  {mirror:>9}  {len(pairs[sm.number]):>5}  "
              f"{sm.description()}")
        print(f"{'':>28}features: {', '.join(sm.joints)}")
    return 0


def cmd_pairs(args: argparse.Namespace) -> int:
    from ..collision_pairs import PAIRS_FILE, derive_pairs

    robot = robot_of(args)
    report = derive_pairs(robot, samples=args.samples, seed=args.seed, always=args.always,
                          overlap=args.overlap, progress=True)
    out = save_report(robot, report, args, PAIRS_FILE)
    for k, v in report["submodels"].items():
        print(f"submodel {k:>2}: {len(v['checked']):>3} checked, "
              f"{len(v['excluded']):>3} excluded  ({v['links']})")
    print(f"wrote {out}")
    return 0


def cmd_certify_pairs(args: argparse.Namespace) -> int:
    from ..pair_bounds import certify_pairs

    robot = robot_of(args)
    out_dir = args.out_dir or (None if args.replace_shipped
                               else os.path.join(RESULTS, "pair_bounds"))
    summary = certify_pairs(robot, out_dir, step=args.step)
    for t in summary["pairs"]:
        print(f"{' - '.join(t['pair']):<28} {', '.join(t['joints']):<34} "
              f"{t['nodes']:>6} nodes  {100 * t['min_m']:.2f}-{100 * t['max_m']:.2f} cm  "
              f"slack <= {1e3 * t['max_slack_m']:.1f} mm")
    print(f"wrote {len(summary['pairs'])} tables")
    return 0


def cmd_symmetry(args: argparse.Namespace) -> int:
    from ..symmetry import SYMMETRY_FILE, measure_symmetry

    robot = robot_of(args)
    report = measure_symmetry(robot, samples=args.samples, seed=args.seed)
    out = save_report(robot, report, args, SYMMETRY_FILE)
    print(f"{'SM':>3}  {'max |d_k(Mq) - d_partner(q)| [mm]':>34}  {'99th pct [mm]':>13}")
    for k, v in report["max_error_m"].items():
        print(f"{k:>3}  {v * 1e3:>34.3f}  {report['p99_error_m'][k] * 1e3:>13.3f}")
    verdict = "symmetric" if report["symmetric"] else "NOT symmetric"
    print(f"{verdict} to {report['tolerance_m'] * 1e3:g} mm: learn {report['networks']} "
          f"networks; wrote {out}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from ..demo import run_demo

    return run_demo(robot_of(args), trials=args.trials, out=args.out)


def cmd_render_posture(args: argparse.Namespace) -> int:
    from ..mesh_checker import MeshChecker
    from ..postures import POSTURES, posture
    from ..sim import save_posture_png

    robot = robot_of(args)
    if args.posture in POSTURES:
        q = posture(args.posture, robot)
    else:
        q = np.asarray([float(v) for v in args.posture.split(",")])
        if q.shape not in ((29,), (36,)):
            raise ValueError(f"--posture takes a named posture {sorted(POSTURES)} or 29 "
                             f"(joints) or 36 (floating base) comma-separated numbers; got "
                             f"{q.size} numbers")
    joints = robot.check_posture(q[-29:])
    links = MeshChecker(robot).collided_links(joints, args.threshold)
    title = f"{args.posture[:40]}: " + (f"collided: {', '.join(links)}" if links
                                         else "collision-free")
    print(save_posture_png(args.out, q, links, robot, title))
    print(title)
    return 0


def register(sub) -> None:
    """Add this module's subcommands to the ``sca-gym`` parser's ``sub``."""
    p = sub.add_parser("info", help="print joints, limits and the ten submodels")
    p.set_defaults(func=cmd_info)
    p = sub.add_parser("pairs", help="derive the checked link pairs of every submodel")
    p.add_argument("--samples", type=int, default=2000, help="uniform postures sampled")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--always", type=float, default=0.95,
                   help="exclude pairs closer than 1 cm in at least this share of postures")
    p.add_argument("--overlap", type=float, default=0.30,
                   help="exclude pairs <= 3 joints apart closer than 1 cm in this share")
    p.add_argument("--out", help="output JSON (default: results/collision_pairs.json)")
    p.add_argument("--replace-shipped", action="store_true",
                   help="write over the shipped collision_pairs.json (without --out)")
    p.set_defaults(func=cmd_pairs)
    p = sub.add_parser("certify-pairs", help="tabulate exact distances of pairs moved by "
                       "two joints (lets labels skip their mesh distances)")
    p.add_argument("--step", type=float, default=0.01, help="grid step (rad)")
    p.add_argument("--out-dir", help="folder for pair_bounds.npz/.json (default: "
                   "results/pair_bounds)")
    p.add_argument("--replace-shipped", action="store_true",
                   help="write over the shipped pair_bounds files (without --out-dir)")
    p.set_defaults(func=cmd_certify_pairs)
    p = sub.add_parser("symmetry", help="measure the left/right mirror symmetry")
    p.add_argument("--samples", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="output JSON (default: results/symmetry.json)")
    p.add_argument("--replace-shipped", action="store_true",
                   help="write over the shipped symmetry.json (without --out)")
    p.set_defaults(func=cmd_symmetry)
    p = sub.add_parser("demo", help="shipped Gamma vs the mesh checker, then a short "
                       "pick-up IK benchmark (the main job of `make demo`)")
    p.add_argument("--trials", type=int, default=50, help="boxes of the IK benchmark")
    p.add_argument("--out", default="demo_output", help="folder for JSON and pictures")
    p.set_defaults(func=cmd_demo)
    p = sub.add_parser("render-posture", help="PNG of a posture, collided links in red")
    p.add_argument("--posture", default="zero",
                   help="a named posture or comma-separated joint angles (rad)")
    p.add_argument("--threshold", type=float, default=1e-6,
                   help="links closer than this (m) are drawn red (default: contact)")
    p.add_argument("--out", default="posture.png")
    p.set_defaults(func=cmd_render_posture)
