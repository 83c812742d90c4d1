"""Data and learning: dataset, pack, train, evaluate, report, models, rebuild, study,
stamp-weights."""

from __future__ import annotations

import argparse
import os
import sys

from ..geometry import GEOMETRIES
from .common import RESULTS, robot_of


def _anchors(args: argparse.Namespace):
    """The anchors' features of ``--around`` (None without it)."""
    if args.around is None:
        return None
    import numpy as np

    from ..dataset.anchors import anchor_features, read_anchor_file
    from ..submodels import submodel

    if args.around.endswith(".npz"):  # another dataset's anchors, as it keeps them
        return read_anchor_file(args.around, submodel(args.submodel).dim)
    try:
        postures = np.load(args.around, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ValueError(f"--around {args.around}: not a readable .npy file of postures "
                         f"({exc}); write one with `sca-gym pickup-postures` or "
                         f"numpy.save") from exc
    if not isinstance(postures, np.ndarray):
        raise ValueError(f"--around {args.around}: an .npz archive; give an .npy file of "
                         f"one (N, 29) array of postures in radians, or a dataset's "
                         f"anchors file named .npz")
    return anchor_features(robot_of(args), submodel(args.submodel), postures)


def cmd_dataset(args: argparse.Namespace) -> int:
    from ..dataset import DatasetConfig, generate_dataset
    from ..dataset.anchors import digest
    from ..labels import COLLIDED, NEAR

    anchors = _anchors(args)
    config = DatasetConfig(
        submodel=args.submodel, size=args.size, seed=args.seed, margin=args.margin,
        near_band=args.near_band if args.near_band is not None else NEAR - COLLIDED,
        ratios=None if args.uniform else tuple(args.ratios), balance=args.balance,
        budget=args.budget, chunk_size=args.chunk_size, quantize=args.quantize,
        geometry=args.geometry, at_limits=args.at_limits,
        around=None if anchors is None else digest(anchors), spread=tuple(args.spread),
        robot=args.model)
    manifest = generate_dataset(config, args.out, workers=args.workers, backend=args.backend,
                                ray_address=args.ray_address, progress=not args.quiet,
                                anchors=anchors)
    dep = manifest["departure_from_uniform"]
    print(f"{args.out}: {manifest['records']} records {manifest['counts']}; uniform label "
          f"rates {dep['uniform_label_rates']}; perturbed share {dep['perturbed_share']:.2f}")
    return 0


def cmd_pickup_postures(args: argparse.Namespace) -> int:
    import numpy as np

    from ..ik import pickup

    boxes = pickup.sample_boxes(args.boxes, args.seed, pickup.BOX_RANGE)
    q = pickup.pickup_postures(robot_of(args), boxes, iterations=args.iterations,
                               mirror=args.mirror)
    out_dir = os.path.dirname(os.path.abspath(args.out))
    os.makedirs(out_dir, exist_ok=True)
    np.save(args.out, q)
    print(f"wrote {args.out}: {len(q)} postures (29 joints, rad) of the plain pick-up IK "
          f"towards {args.boxes} boxes (seed {args.seed})"
          + (", with their mirror images" if args.mirror else ""))
    return 0


def cmd_pack(args: argparse.Namespace) -> int:
    from ..dataset import load_dataset, pack_dataset

    size = pack_dataset(load_dataset(args.dataset), args.file)
    print(f"wrote {args.file} ({size / 1e6:.2f} MB)")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    import shlex

    from ..learning import TrainConfig, train_model

    if args.threads is not None:
        import torch

        torch.set_num_threads(args.threads)
    config = TrainConfig(seed=args.seed, hidden=tuple(args.hidden), max_epochs=args.max_epochs,
                         max_minutes=args.max_minutes, device=args.device)
    model = train_model(args.data, args.out, method=args.method, margin=args.margin,
                        config=config, command="sca-gym " + shlex.join(sys.argv[1:]),
                        progress=not args.quiet, kernel_size=args.kernel_size,
                        submodel=args.submodel, point_pairs=args.point_pairs,
                        fresh=args.fresh, checkpoint_minutes=args.checkpoint_minutes)
    t = model.card["training"]
    print(f"submodel {args.submodel} ({args.method}): training accuracy "
          f"{t['train_accuracy']:.4f}, {t['seconds']:.0f} s; wrote {args.out}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from ..io import write_json
    from ..learning import evaluate_model, load_model, model_files

    model = load_model(args.model_dir, args.submodel, robot_of(args))
    metrics = evaluate_model(model, args.data, args.margin)
    print(f"submodel {args.submodel} on {args.data} ({metrics['samples']} postures, margin "
          f"{metrics['margin_m']} m):")
    for k in ("accuracy", "TPR", "TNR", "TN", "TP", "FN", "FP", "false_free_rate"):
        print(f"  {k:<16}{metrics[k]:.4f}")
    if args.record:
        model.card.setdefault("metrics", {})[args.record] = metrics
        write_json(model.card, model_files(args.model_dir, args.submodel)[1])
        print(f"recorded as metrics.{args.record} in the model card")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from ..learning import TrainConfig
    from ..learning.report import METHODS, merge_reports, run_report

    config = TrainConfig(max_epochs=args.max_epochs, max_minutes=args.max_minutes)
    if args.merge:
        merge_reports(args.merge, args.out)
    elif args.recipe:
        from ..learning.recipe import Recipe

        recipe = Recipe.read(args.recipe)
        if args.set not in recipe.sets:
            raise ValueError(f"--set names none of {args.recipe}'s model sets "
                             f"({', '.join(recipe.sets)})")
        if args.methods not in (None, ["nn"]):
            raise ValueError("--recipe runs Table VI of a set's networks: --methods nn only")
        spec = recipe.sets[args.set]
        numbers = tuple(args.submodels or spec["submodels"])
        untrained = sorted(set(numbers) - set(spec["submodels"]))
        if untrained:
            raise ValueError(f"the set {args.set} trains no network of submodels {untrained}")
        extra = [k for k in numbers if recipe.extras(args.set, k)]
        if extra:
            raise ValueError(f"the set {args.set}'s networks of {extra} train on extra parts "
                             f"besides their dataset; Table VI splits one dataset")
        if recipe.torch_threads:  # as the recipe's networks were trained
            import torch

            torch.set_num_threads(recipe.torch_threads)
        root = args.data_root or "data"
        tests = os.path.join(args.held_out or recipe.root, "testsets" + (
            "" if recipe.geometry == "exact" else f"-{recipe.geometry}"))
        held_out = {k: {kind: os.path.join(tests, f"sm{k:02d}-{kind}.npz")
                        for kind in recipe.tests} for k in numbers}
        missing = [p for sets in held_out.values() for p in sets.values()
                   if not os.path.exists(p)]
        if missing:
            raise ValueError(f"no held-out set {missing[0]}: `sca-gym rebuild --recipe "
                             f"{args.recipe}` makes them, or pass --held-out")
        run_report(root, args.out, methods=("nn",), repetitions=args.repetitions,
                   test_size=args.test_size, submodels=numbers,
                   margin=spec["margin"] if args.margin is None else args.margin,
                   config=config, networks=recipe.networks(args.set),
                   folders={k: recipe.train_folder(root, k, args.set) for k in numbers},
                   held_out=held_out)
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


def cmd_models(args: argparse.Namespace) -> int:
    from ..boundary import Boundary
    from ..learning.tables import gamma_margins_table, models_table

    boundary = Boundary.load(args.models, args.margin, robot_of(args))
    print(f"{boundary.folder}: metrics on the committed held-out sets; paper = Table VI "
          f"test accuracy / TNR")
    print(models_table(boundary))
    if args.gamma_margins:
        print()
        print(gamma_margins_table(boundary, args.gamma_margins))
    return 0


def cmd_rebuild(args: argparse.Namespace) -> int:
    from ..boundary.boundary import models_folder
    from ..ik.pickup import recipe_postures
    from ..learning.recipe import RECIPE, rebuild

    recipe = args.recipe or os.path.join(os.path.dirname(models_folder()), RECIPE)
    out = args.out or os.path.join(RESULTS, "models")
    cards = rebuild(recipe, out, args.data_root, args.workers, args.max_minutes,
                    progress=not args.quiet, only=args.submodels, postures=recipe_postures)
    for name, by_number in cards.items():
        for k, card in by_number.items():
            m = card["metrics"]
            print(f"{name} submodel {k:>2}: " + ", ".join(
                f"{kind} {m[kind]['accuracy']:.4f}" for kind in m if "_truth_" not in kind))
    print(f"wrote {out}")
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
    write_json({"geometry": args.agreement, "models": args.model_dir,
                "threshold_m": None if args.model_dir else args.threshold,
                "truth": "exact meshes, collided below 0.01 m", "submodels": report}, path)
    print(f"wrote {path}")
    return 0


def cmd_stamp_weights(args: argparse.Namespace) -> int:
    from ..learning.model import stamp_weights

    changed = stamp_weights(args.folder)
    for path in changed:
        print(f"stamped {path}")
    print(f"{len(changed)} card(s) stamped in {args.folder}")
    return 0


def register(sub) -> None:
    """Add this module's subcommands to the ``sca-gym`` parser's ``sub``."""
    from ..learning.checkpoint import CHECKPOINT_MINUTES

    p = sub.add_parser("dataset", help="generate (or resume) a submodel's dataset")
    p.add_argument("--submodel", type=int, required=True, help="1..10 (paper Table I)")
    p.add_argument("--size", type=int, required=True, help="number of records")
    p.add_argument("--out", required=True, help="dataset folder (created; resumable)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="worker processes (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--ray-address", help="address of a running Ray cluster (ray backend)")
    p.add_argument("--margin", type=float, default=0.01,
                   help="collided threshold in metres (default: %(default)s)")
    p.add_argument("--near-band", type=float,
                   help="width of the near band above the margin, m (default 0.04)")
    p.add_argument("--ratios", type=float, nargs=3, default=(0.5, 0.35, 0.15),
                   metavar=("COLLIDED", "NEAR", "FREE"), help="bucket shares")
    p.add_argument("--uniform", action="store_true",
                   help="keep every uniform sample (unbalanced test sets)")
    p.add_argument("--balance", choices=("perturb", "none"), default="perturb",
                   help="balancing heuristic for buckets uniform sampling fills slowly")
    p.add_argument("--budget", type=int, default=50, help="max proposals per record")
    p.add_argument("--chunk-size", type=int, default=2000)
    p.add_argument("--quantize", type=int, help="snap features to 2**bits grid cells")
    p.add_argument("--geometry", choices=tuple(GEOMETRIES), default="exact",
                   help="ground-truth collision geometry: exact meshes, or the hands as "
                        "their convex hull or bounding box, or as the paper authors' palm "
                        "boxes")
    p.add_argument("--at-limits", type=float, default=0.0, metavar="SHARE",
                   help="share of the joints of each uniform proposal put at one of their "
                        "limits (the joint box's corners, where saturating policies go)")
    p.add_argument("--around", metavar="POSTURES.npy",
                   help="draw the proposals around these postures (N, 29) in radians "
                        "instead of uniformly: where a task goes (sca-gym pickup-postures); "
                        "or around the anchors.npz of another dataset of the submodel")
    p.add_argument("--spread", type=float, nargs=2, default=(0.01, 0.1),
                   metavar=("LOW", "HIGH"), help="with --around: range of the log-uniform "
                   "noise scale around a posture, as a share of each joint's range")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_dataset)
    p = sub.add_parser("pickup-postures", help="postures of the plain pick-up IK, anchors "
                       "for `sca-gym dataset --around`")
    p.add_argument("--boxes", type=int, default=2000, help="boxes, drawn in the "
                   "benchmark's area (default: %(default)s)")
    p.add_argument("--seed", type=int, default=1, help="box seed; the IK benchmark's is 0 "
                   "(default: %(default)s)")
    p.add_argument("--iterations", type=int, default=15,
                   help="IK iterations per box (default: %(default)s)")
    p.add_argument("--mirror", action="store_true",
                   help="add each posture's mirror image (left and right swapped)")
    p.add_argument("--out", required=True, help="output .npy, (N, 29) radians")
    p.set_defaults(func=cmd_pickup_postures)
    p = sub.add_parser("pack", help="pack a dataset folder into one compact npz file")
    p.add_argument("dataset", help="dataset folder")
    p.add_argument("file", help="output .npz")
    p.set_defaults(func=cmd_pack)
    p = sub.add_parser("train", help="learn a submodel's boundary function Gamma")
    p.add_argument("--submodel", type=int, required=True)
    p.add_argument("--method", choices=("nn", "nn-points", "svm", "sparse-svm"),
                   default="nn", help="nn: the paper's network on the joints; nn-points: "
                   "on the joints and the distances between points of the two limbs "
                   "(submodels 1, 2, 3, 8); svm, sparse-svm: the kernel baselines")
    p.add_argument("--point-pairs", nargs="+", metavar="PAIR", help="nn-points: the "
                   "distances by name, point pairs like 'l_hand:0|r_upper_arm' first, then segment "
                   "(capsule-axis) pairs like 'l_hand:axis|r_forearm:axis' (default: the 169 "
                   "point pairs)")
    p.add_argument("--kernel-size", type=int, default=20000,
                   help="records the svm / sparse-svm is trained on")
    p.add_argument("--data", required=True, nargs="+", metavar="DATA",
                   help="dataset folder or packed file; several (of one submodel) train "
                        "together, e.g. uniform data and data drawn --around a task's "
                        "postures")
    p.add_argument("--out", required=True, help="model folder (smNN.npz + smNN.json)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--margin", type=float, help="collided threshold, m (default: the "
                   "dataset's)")
    p.add_argument("--hidden", type=int, nargs="+", default=[50, 30, 10],
                   help="hidden widths of the network (the paper's: 50 30 10)")
    p.add_argument("--max-epochs", type=int, default=400)
    p.add_argument("--max-minutes", type=float, default=15.0)
    p.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda")
    p.add_argument("--threads", type=int, help="CPU threads of torch (default: torch's)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--checkpoint-minutes", type=float, default=CHECKPOINT_MINUTES,
                   help="a network's training saves its state in OUT/smNN.checkpoint.pt this "
                        "often; the same command resumes it after an interruption "
                        "(default: %(default)s)")
    p.add_argument("--fresh", action="store_true", help="discard a checkpoint in OUT and "
                   "train from the first epoch")
    p.set_defaults(func=cmd_train)
    p = sub.add_parser("evaluate", help="metrics of a model on a held-out dataset")
    p.add_argument("--model-dir", required=True, help="model folder (smNN.npz + .json)")
    p.add_argument("--submodel", type=int, required=True)
    p.add_argument("--data", required=True, help="dataset folder or packed file")
    p.add_argument("--margin", type=float, help="truth threshold, m (default: the model's)")
    p.add_argument("--record", help="store the metrics in the model card under this name")
    p.set_defaults(func=cmd_evaluate)
    p = sub.add_parser("report", help="the paper's protocol: Tables II and IV-VI")
    p.add_argument("--data-root", help="folder of smNN datasets (default: data/train); "
                   "with --recipe, the DATA_ROOT its datasets are under (default: data)")
    p.add_argument("--out", default="results", help="folder for report.json, tables.md")
    p.add_argument("--methods", nargs="+", choices=("nn", "svm", "sparse-svm"),
                   help="methods to run (default: all three)")
    p.add_argument("--recipe", help="Table VI of a recipe's model set instead: its networks "
                   "(widths, point distances), datasets and margin (with --set)")
    p.add_argument("--set", help="the recipe's model set (e.g. nn-paper)")
    p.add_argument("--held-out", metavar="FOLDER",
                   help="with --recipe: where its held-out sets are, each split's networks "
                        "are scored on them too (default: the recipe's folder, as `sca-gym "
                        "rebuild` puts them: FOLDER/testsets[-GEOMETRY]/smNN-KIND.npz)")
    p.add_argument("--repetitions", type=int, default=5)
    p.add_argument("--test-size", type=int, default=30000)
    p.add_argument("--kernel-size", type=int, default=20000,
                   help="training rows of the SVM (the budgeted RBF expansion uses all)")
    p.add_argument("--submodels", type=int, nargs="+")
    p.add_argument("--margin", type=float)
    p.add_argument("--max-epochs", type=int, default=400)
    p.add_argument("--max-minutes", type=float, default=15.0,
                   help="a network's training stops after this many minutes")
    p.add_argument("--merge", nargs="+", metavar="REPORT_JSON",
                   help="instead of running: merge these report.json files (same settings, "
                        "e.g. one run per method or per core) into --out, with the tables")
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("models", help="the shipped models and their held-out metrics")
    p.add_argument("--models", default="icub_v2_5", help="model set name or folder")
    p.add_argument("--gamma-margins", type=float, nargs="+", metavar="M",
                   help="also tabulate validity margins on Gamma: collided passed / free "
                        "rejected on the uniform held-out sets")
    p.add_argument("--margin", default="1cm")
    p.set_defaults(func=cmd_models)
    p = sub.add_parser("rebuild", help="run a model recipe: datasets, test sets, training, "
                       "metrics (resumable)")
    p.add_argument("--recipe", help="recipe file (default: the shipped icub_v2_5 one)")
    p.add_argument("--out", help="model collection folder (default: results/models; the "
                   "shipped one is written only when named)")
    p.add_argument("--data-root", default="data", help="datasets go to DATA_ROOT/train, /test")
    p.add_argument("--workers", type=int, default=2, help="dataset worker processes")
    p.add_argument("--max-minutes", type=float, default=15.0, help="per network")
    p.add_argument("--submodels", type=int, nargs="+", help="these submodels only "
                   "(default: every one of the recipe)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_rebuild)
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
    p = sub.add_parser("stamp-weights", help="add the weights' SHA-256 to model cards that "
                       "lack one (only for weights known to be the cards' own)")
    p.add_argument("folder", help="model folder (smNN.npz + smNN.json)")
    p.set_defaults(func=cmd_stamp_weights)
