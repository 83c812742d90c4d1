"""Figures: plot slice."""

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
