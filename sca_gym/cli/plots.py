"""Figures: plot slice, plot curves."""

from __future__ import annotations

import argparse

from .common import robot_of


def cmd_plot_slice(args: argparse.Namespace) -> int:
    from ..plots.slice import plot_slice

    summary = plot_slice(robot_of(args), args.submodel, tuple(args.joints), args.out,
                         base=args.posture, resolution=args.resolution,
                         mesh_resolution=args.mesh_resolution, models=args.models,
                         margin=args.margin)
    print(f"wrote {args.out}: learned and mesh labels agree on "
          f"{100 * summary['label_agreement']:.1f} % of the grid")
    for kind in ("learned", "mesh"):
        if not summary[f"{kind}_boundary"]:
            print(f"note: the slice holds no {kind} boundary (one class everywhere)")
    return 0


def cmd_plot_curves(args: argparse.Namespace) -> int:
    from ..plots.curves import plot_curves

    result = plot_curves(args.root, args.out, args.json, args.compare)
    for name, s in result["series"].items():
        final = s["final"]
        if final is None:
            print(f"{name}: {len(s['seeds'])} run(s), none finished")
            continue
        succ, cost = final["success_rate"], final["collision_steps_per_episode"]
        print(f"{name}: {final['seeds']} seed(s), final success {succ['mean']:.3f} "
              f"(min {succ['min']:.2f}, max {succ['max']:.2f}), collision steps per "
              f"episode {cost['mean']:.2f}")
    if "parity" in result:
        p = result["parity"]
        fewer = ("none with the filter" if p["collision_ratio"] is None
                 else f"{p['collision_ratio']:.1f}x fewer")
        print(f"parity: success {p['filtered']} - {p['unfiltered']} = "
              f"{p['success_gap']:+.3f} (target >= -{p['tolerance']}: "
              f"{'met' if p['success_ok'] else 'missed'}); collision steps {fewer} "
              f"(target >= {p['factor']:g}x fewer: "
              f"{'met' if p['collision_ok'] else 'missed'})")
    print(f"wrote {args.out}" + (f" and {args.json}" if args.json else ""))
    return 0


def register(sub) -> None:
    """Add this module's subcommands to the ``sca-gym`` parser's ``sub``."""
    plot = sub.add_parser("plot", help="figures (PNG)").add_subparsers(dest="plot",
                                                                       required=True)
    p = plot.add_parser("slice", help="Gamma over two joints with the true boundary "
                        "(paper Fig. 2)")
    p.add_argument("--submodel", type=int, required=True)
    p.add_argument("--joints", nargs=2, required=True, metavar=("A", "B"))
    p.add_argument("--posture", default="home", help="posture of the other joints")
    p.add_argument("--resolution", type=int, default=80)
    p.add_argument("--mesh-resolution", type=int, default=40)
    p.add_argument("--models", default="icub_v2_5")
    p.add_argument("--margin", default="1cm")
    p.add_argument("--out", default="slice.png")
    p.set_defaults(func=cmd_plot_slice)
    p = plot.add_parser("curves", help="learning curves of RL runs (examples/train.py): "
                        "success and collision steps against steps, mean and spread "
                        "over seeds")
    p.add_argument("root", help="folder of runs: ROOT/SERIES/seedK/curve.json")
    p.add_argument("--compare", nargs=2, metavar=("UNFILTERED", "FILTERED"),
                   help="judge safe-RL parity between these two series")
    p.add_argument("--out", default="curves.png", help="PNG")
    p.add_argument("--json", default=None, help="the numbers, as JSON")
    p.set_defaults(func=cmd_plot_curves)
