"""Data and learning: dataset, pickup-postures, pack, train, evaluate, models, rebuild,
calibrate, stamp-weights."""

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
                         max_minutes=args.max_minutes, device=args.device,
                         restarts=args.restarts, tnr=args.tnr)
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


def cmd_calibrate(args: argparse.Namespace) -> int:
    import shlex
    import shutil

    from ..boundary.boundary import models_folder
    from ..learning.false_free import calibrate_folder
    from ..learning.recipe import RECIPE, Recipe, calibration_sets, shown_path

    path = args.recipe or os.path.join(os.path.dirname(models_folder()), RECIPE)
    recipe = Recipe.read(path)
    if args.set not in recipe.sets:
        raise ValueError(f"{path} has no model set {args.set!r}; one of {sorted(recipe.sets)}")
    source = args.model_dir or os.path.join(os.path.dirname(os.path.abspath(path)), args.set)
    out = args.out or os.path.join(RESULTS, "models", args.set)
    rates, sets = calibration_sets(recipe, args.set, args.data_root, args.submodels,
                                   args.workers, progress=not args.quiet)
    if not rates:
        raise ValueError(f"set {args.set} of {path} moves no network's zero (no "
                         f"false_free_of{' for these submodels' if args.submodels else ''})")
    if os.path.abspath(out) != os.path.abspath(source):
        shutil.copytree(source, out, dirs_exist_ok=True)  # the set, then its zeros moved
    command = shlex.join(["sca-gym", "calibrate", "--recipe", shown_path(path), "--set",
                          args.set, "--model-dir", shown_path(source), "--out", shown_path(out)])
    calibrate_folder(out, rates, sets, recipe.sets[args.set].get("mirrored", []),
                     robot_of(args), command=command)
    print(f"wrote {out}")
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
    p.add_argument("--max-minutes", type=float, default=15.0,
                   help="per initialisation (with --restarts)")
    p.add_argument("--restarts", type=int, default=1, help="nn: train from this many "
                   "initialisations, keep the best by validation accuracy")
    p.add_argument("--tnr", type=float, help="nn: then move Gamma's zero so that this share "
                   "of the validation records' collided ones is called collided (e.g. 0.99)")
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
    p = sub.add_parser("calibrate", help="move Gamma's zero to a recipe's false-free "
                       "rates on uniform collided calibration sets (false_free_of)")
    p.add_argument("--recipe", help="recipe file (default: the shipped icub_v2_5 one)")
    p.add_argument("--set", default="nn-1cm", help="the recipe's model set")
    p.add_argument("--model-dir", help="the trained set (default: the recipe's folder/SET)")
    p.add_argument("--out", help="where the calibrated set goes (default: "
                   "results/models/SET; the shipped one is written only when named)")
    p.add_argument("--data-root", default="data", help="calibration sets go to "
                   "DATA_ROOT/calibration/smNN")
    p.add_argument("--workers", type=int, default=2, help="dataset worker processes")
    p.add_argument("--submodels", type=int, nargs="+", help="these networks only")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_calibrate)
    p = sub.add_parser("stamp-weights", help="add the weights' SHA-256 to model cards that "
                       "lack one (only for weights known to be the cards' own)")
    p.add_argument("folder", help="model folder (smNN.npz + smNN.json)")
    p.set_defaults(func=cmd_stamp_weights)
