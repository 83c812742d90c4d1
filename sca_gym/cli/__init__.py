"""The ``sca-gym`` command line: one module per area registers its subcommands."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from . import bench, learning, paper, plots, truth
from .common import document

AREAS = (truth, learning, paper, plots, bench)  #: in the order ``--help`` lists them


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sca-gym",
        description="Learned self-collision avoidance in joint space for the iCub humanoid.")
    parser.add_argument("--model", default="iCubGazeboV2_5",
                        help="iCub model of icub-models (default: %(default)s)")
    sub = parser.add_subparsers(dest="command", required=True)
    for area in AREAS:
        area.register(sub)
    document(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    np.set_printoptions(precision=4, suppress=True)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"sca-gym: error: {exc}", file=sys.stderr)
        return 2
