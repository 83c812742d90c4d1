"""The paper's protocol and the gap to it: report (Tables II, IV-VI), study (the
accuracy factor study, the agreement of ground truths)."""

from __future__ import annotations

import argparse
import os
import sys

from ..geometry import GEOMETRIES
from .common import robot_of


def cmd_report(args: argparse.Namespace) -> int:
    from ..learning import TrainConfig
    from ..learning.report import METHODS, merge_reports, run_report, run_set_report

    config = TrainConfig(max_epochs=args.max_epochs, max_minutes=args.max_minutes,
                         restarts=args.restarts, tnr=args.tnr)
    if args.merge:
        merge_reports(args.merge, args.out, args.replace)
    elif args.recipe:
        if args.methods not in (None, ["nn"]):
            raise ValueError("--recipe runs Table VI of a set's networks: --methods nn only")
        run_set_report(args.recipe, args.set, args.data_root or "data", args.out,
                       tuple(args.submodels or ()), args.margin, args.held_out,
                       args.repetitions, args.test_size, config)
    else:
        run_report(args.data_root or "data/train", args.out,
                   methods=tuple(args.methods or METHODS),
                   repetitions=args.repetitions, test_size=args.test_size,
                   kernel_size=args.kernel_size,
                   submodels=tuple(args.submodels) if args.submodels else None,
                   margin=args.margin, config=config)
    print(open(os.path.join(args.out, "tables.md")).read())
    print(f"wrote {args.out}/report.json and {args.out}/tables.md")
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    from ..learning.study import Variant, run_variant, study_table

    if args.table:
        print(study_table(args.out))
        return 0
    if args.rescore:
        from ..learning.study import rescore

        done = rescore(args.out, args.submodel, args.name)
        print(f"rescored {len(done)} saved variants in {args.out}")
        return 0
    if args.agreement:
        return _print_agreement(args)
    if args.submodel is None or args.data is None or args.name is None:
        print("sca-gym study: --submodel, --data and --name are needed to run a variant "
              "(or --table to print the study)", file=sys.stderr)
        return 2
    variant = Variant(args.name, args.submodel, args.data, args.records, args.threshold,
                      tuple(args.hidden), args.seed, args.max_minutes, args.max_epochs,
                      args.geometry)
    r = run_variant(variant, args.out, progress=not args.quiet)
    tests = ", ".join(f"{k} {m['accuracy']:.4f}" for k, m in r["tests"].items())
    print(f"submodel {args.submodel} {args.name}: train {r['train']['accuracy']:.4f}, "
          f"{tests}; wrote {args.out}")
    return 0


def _print_agreement(args: argparse.Namespace) -> int:
    from ..boundary import Boundary
    from ..io import write_json
    from ..learning.study import boundary_agreement, geometry_agreement

    numbers = ([args.submodel] if args.submodel else
               list(range(1, 11)) if args.model_dir else [1, 2, 4])
    boundary = None
    if args.model_dir:  # the set as Boundary.load serves it: mirrored submodels too
        boundary = Boundary.load(args.model_dir, robot=robot_of(args))
        if boundary.geometry != args.agreement:
            raise ValueError(f"{args.model_dir} learned the {boundary.geometry!r} "
                             f"geometry, not {args.agreement!r}")
    what = (f"the models of {args.model_dir}" if args.model_dir else
            f"{args.agreement} geometry, collided below {100 * args.threshold:g} cm,")
    print(f"{what} against the exact meshes at 1 cm: meshes' collided called free / free "
          f"called collided")
    report = {}
    for k in numbers:
        if boundary is not None:
            report[k] = boundary_agreement(boundary, k)
        else:
            report[k] = geometry_agreement(k, args.agreement, args.threshold, args.out)
        for kind, r in report[k].items():
            print(f"  submodel {k} {kind:<9} ({r['postures']} postures, {r['collided']} "
                  f"collided): {100 * r['collided_called_free']:.1f} % / "
                  f"{100 * r['free_called_collided']:.1f} %")
    name = f"agreement-{args.agreement}-" + ("models" if args.model_dir else f"{args.threshold:g}")
    path = os.path.join(args.out, name + ".json")
    os.makedirs(args.out, exist_ok=True)
    write_json({"geometry": args.agreement, "models": args.model_dir,
                "threshold_m": None if args.model_dir else args.threshold,
                "truth": "exact meshes, collided below 0.01 m", "submodels": report}, path)
    print(f"wrote {path}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("report", help="the paper's protocol: Tables II and IV-VI")
    p.add_argument("--data-root", help="folder of smNN datasets (default: data/train); "
                   "with --recipe, the DATA_ROOT its datasets are under (default: data)")
    p.add_argument("--out", default="results", help="folder for report.json, tables.md")
    p.add_argument("--methods", nargs="+", choices=("nn", "svm", "sparse-svm"),
                   help="methods to run (default: all three)")
    p.add_argument("--recipe", help="Table VI of a recipe's model set instead: its networks "
                   "(widths, point distances), datasets and margin (with --set)")
    p.add_argument("--set", help="the recipe's model set (e.g. nn-paper)")
    p.add_argument("--held-out", metavar="FOLDER", help="with --recipe: each split is scored "
                   "on FOLDER/testsets[-GEOMETRY]/smNN-KIND.npz too (default: the recipe's)")
    p.add_argument("--repetitions", type=int, default=5)
    p.add_argument("--test-size", type=int, default=30000)
    p.add_argument("--kernel-size", type=int, default=20000,
                   help="training rows of the SVM (the budgeted RBF expansion uses all)")
    p.add_argument("--submodels", type=int, nargs="+")
    p.add_argument("--margin", type=float)
    p.add_argument("--max-epochs", type=int, default=400)
    p.add_argument("--max-minutes", type=float, default=15.0,
                   help="a network's training stops after this many minutes")
    p.add_argument("--restarts", type=int, default=1, help="each split's network from "
                   "this many initialisations, the best by validation accuracy kept")
    p.add_argument("--tnr", type=float, help="each split's network with Gamma's zero moved "
                   "to this true-negative rate on its validation records")
    p.add_argument("--merge", nargs="+", metavar="REPORT_JSON",
                   help="instead of running: merge these report.json files (same settings, "
                        "e.g. one run per method or per core) into --out, with the tables")
    p.add_argument("--replace", action="store_true", help="with --merge: a submodel in a "
                   "later file replaces its rows from the earlier ones (a re-run network)")
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("study", help="factor study: train one variant of today's setting "
                       "and judge it on the held-out sets (or --table)")
    p.add_argument("--name", help="variant name (result: OUT/smNN-NAME.json; an existing "
                   "result is kept)")
    p.add_argument("--submodel", type=int)
    p.add_argument("--data", help="training dataset folder or packed file")
    p.add_argument("--records", type=int, default=300_000,
                   help="first records of the dataset to use, 10%% of them for validation "
                        "(default: %(default)s, the shipped models' 270k + 30k)")
    p.add_argument("--threshold", type=float, default=0.01,
                   help="collided below this distance, m (default: %(default)s)")
    p.add_argument("--hidden", type=int, nargs="+", default=[50, 30, 10],
                   help="hidden widths (default: the paper's 50 30 10)")
    p.add_argument("--seed", type=int, default=0, help="(default: %(default)s)")
    p.add_argument("--max-minutes", type=float, default=15.0, help="(default: %(default)s)")
    p.add_argument("--max-epochs", type=int, default=400, help="(default: %(default)s)")
    p.add_argument("--out", default="results/study", help="(default: %(default)s)")
    p.add_argument("--geometry", choices=tuple(GEOMETRIES), default="exact",
                   help="ground-truth geometry of the training data (the held-out "
                        "postures are relabelled in it)")
    p.add_argument("--table", action="store_true", help="print the table of OUT and exit")
    p.add_argument("--agreement", choices=tuple(GEOMETRIES),
                   help="how the labels of this ground-truth geometry (collided below "
                        "--threshold) depart from the exact meshes' at 1 cm, on the held-out "
                        "postures of --submodel (default: 1, 2, 4); no training. With "
                        "--model-dir: how that folder's models of this geometry do")
    p.add_argument("--model-dir", help="with --agreement: a model folder of that geometry")
    p.add_argument("--rescore", action="store_true",
                   help="judge the saved variant networks of OUT on today's held-out sets")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_study)
