"""The ``sca-gym`` command line."""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def _robot(args: argparse.Namespace):
    from .robot import ICub

    return ICub(args.model)


RESULTS = "results"  #: default output folder (git-ignored): no command overwrites shipped files


def _shipped_or_results(robot, out: str | None, filename: str, replace: bool) -> str:
    """Where a command that can remake a shipped file writes: ``out``, or the shipped
    file itself only with ``--replace-shipped``, else ``results/<filename>``."""
    from .collision_pairs import model_dir

    if out:
        return out
    if replace:
        return os.path.join(model_dir(robot), filename)
    os.makedirs(RESULTS, exist_ok=True)
    return os.path.join(RESULTS, filename)


def _save(robot, report: dict, args: argparse.Namespace, filename: str) -> str:
    """Write a report where :func:`_shipped_or_results` says."""
    from .io import write_json

    path = _shipped_or_results(robot, args.out, filename, args.replace_shipped)
    write_json(report, path)
    return path


def cmd_info(args: argparse.Namespace) -> int:
    from .boundary import Boundary
    from .collision_pairs import load_pairs
    from .submodels import SUBMODELS

    robot = _robot(args)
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
    from .collision_pairs import PAIRS_FILE, derive_pairs

    robot = _robot(args)
    report = derive_pairs(robot, samples=args.samples, seed=args.seed, always=args.always,
                          overlap=args.overlap, progress=True)
    out = _save(robot, report, args, PAIRS_FILE)
    for k, v in report["submodels"].items():
        print(f"submodel {k:>2}: {len(v['checked']):>3} checked, "
              f"{len(v['excluded']):>3} excluded  ({v['links']})")
    print(f"wrote {out}")
    return 0


def cmd_certify_pairs(args: argparse.Namespace) -> int:
    from .pair_bounds import certify_pairs

    robot = _robot(args)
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
    from .symmetry import SYMMETRY_FILE, measure_symmetry

    robot = _robot(args)
    report = measure_symmetry(robot, samples=args.samples, seed=args.seed)
    out = _save(robot, report, args, SYMMETRY_FILE)
    print(f"{'SM':>3}  {'max |d_k(Mq) - d_partner(q)| [mm]':>34}  {'99th pct [mm]':>13}")
    for k, v in report["max_error_m"].items():
        print(f"{k:>3}  {v * 1e3:>34.3f}  {report['p99_error_m'][k] * 1e3:>13.3f}")
    verdict = "symmetric" if report["symmetric"] else "NOT symmetric"
    print(f"{verdict} to {report['tolerance_m'] * 1e3:g} mm: learn {report['networks']} "
          f"networks; wrote {out}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    return run_demo(_robot(args), trials=args.trials, out=args.out)


def cmd_dataset(args: argparse.Namespace) -> int:
    from .dataset import DatasetConfig, generate_dataset
    from .labels import COLLIDED, NEAR

    config = DatasetConfig(
        submodel=args.submodel, size=args.size, seed=args.seed, margin=args.margin,
        near_band=args.near_band if args.near_band is not None else NEAR - COLLIDED,
        ratios=None if args.uniform else tuple(args.ratios), balance=args.balance,
        budget=args.budget, chunk_size=args.chunk_size, quantize=args.quantize,
        geometry=args.geometry,
        robot=args.model)
    manifest = generate_dataset(config, args.out, workers=args.workers, backend=args.backend,
                                ray_address=args.ray_address, progress=not args.quiet)
    dep = manifest["departure_from_uniform"]
    print(f"{args.out}: {manifest['records']} records {manifest['counts']}; uniform label "
          f"rates {dep['uniform_label_rates']}; perturbed share {dep['perturbed_share']:.2f}")
    return 0


def cmd_rebuild(args: argparse.Namespace) -> int:
    from .boundary.boundary import models_folder
    from .learning.recipe import RECIPE, rebuild

    recipe = args.recipe or os.path.join(os.path.dirname(models_folder()), RECIPE)
    out = args.out or os.path.join(RESULTS, "models")
    cards = rebuild(recipe, out, args.data_root, args.workers, args.max_minutes,
                    progress=not args.quiet, only=args.submodels)
    for name, by_number in cards.items():
        for k, card in by_number.items():
            m = card["metrics"]
            print(f"{name} submodel {k:>2}: " + ", ".join(
                f"{kind} {m[kind]['accuracy']:.4f}" for kind in m if "_truth_" not in kind))
    print(f"wrote {out}")
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    from .learning.study import Variant, run_variant, study_table

    if args.table:
        print(study_table(args.out))
        return 0
    if args.rescore:
        from .learning.study import rescore

        print(f"rescored {len(rescore(args.out))} saved variants in {args.out}")
        return 0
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


def cmd_stamp_weights(args: argparse.Namespace) -> int:
    from .learning.model import stamp_weights

    changed = stamp_weights(args.folder)
    for path in changed:
        print(f"stamped {path}")
    print(f"{len(changed)} card(s) stamped in {args.folder}")
    return 0


def cmd_pack(args: argparse.Namespace) -> int:
    from .dataset import load_dataset, pack_dataset

    size = pack_dataset(load_dataset(args.dataset), args.file)
    print(f"wrote {args.file} ({size / 1e6:.2f} MB)")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    import shlex

    from .learning import TrainConfig, train_model

    if args.threads is not None:
        import torch

        torch.set_num_threads(args.threads)
    config = TrainConfig(seed=args.seed, hidden=tuple(args.hidden), max_epochs=args.max_epochs,
                         max_minutes=args.max_minutes, device=args.device)
    model = train_model(args.data, args.out, method=args.method, margin=args.margin,
                        config=config, command="sca-gym " + shlex.join(sys.argv[1:]),
                        progress=not args.quiet, kernel_size=args.kernel_size,
                        submodel=args.submodel)
    t = model.card["training"]
    print(f"submodel {args.submodel} ({args.method}): training accuracy "
          f"{t['train_accuracy']:.4f}, {t['seconds']:.0f} s; wrote {args.out}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from .io import write_json
    from .learning import evaluate_model, load_model, model_files

    model = load_model(args.model_dir, args.submodel, _robot(args))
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


def cmd_plot_slice(args: argparse.Namespace) -> int:
    from .plots.slice import plot_slice

    summary = plot_slice(_robot(args), args.submodel, tuple(args.joints), args.out,
                         base=args.posture, resolution=args.resolution,
                         mesh_resolution=args.mesh_resolution, models=args.models,
                         margin=args.margin)
    print(f"wrote {args.out}: learned and mesh labels agree on "
          f"{100 * summary['label_agreement']:.1f} % of the grid")
    for kind in ("learned", "mesh"):
        if not summary[f"{kind}_boundary"]:
            print(f"note: the slice holds no {kind} boundary (one class everywhere)")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from .learning import TrainConfig
    from .learning.report import merge_reports, run_report

    if args.merge:
        merge_reports(args.merge, args.out)
    else:
        run_report(args.data_root, args.out, methods=tuple(args.methods),
                   repetitions=args.repetitions, test_size=args.test_size,
                   kernel_size=args.kernel_size,
                   submodels=tuple(args.submodels) if args.submodels else None,
                   margin=args.margin, config=TrainConfig(max_epochs=args.max_epochs))
    print(open(os.path.join(args.out, "tables.md")).read())
    print(f"wrote {args.out}/report.json and {args.out}/tables.md")
    return 0


def cmd_models(args: argparse.Namespace) -> int:
    from .boundary import Boundary
    from .learning import evaluate_boundary
    from .learning.paper import TABLE_VI, paper_row
    from .submodels import SUBMODELS

    boundary = Boundary.load(args.models, args.margin, _robot(args))
    testsets = os.path.join(os.path.dirname(boundary.folder), "testsets")
    print(f"{boundary.folder}: metrics on the held-out sets in {testsets}; paper = Table VI "
          f"test accuracy / TNR")
    print("| SM | network | params | epochs | train s | balanced acc | TPR | TNR | "
          "uniform acc | uniform false-free | paper acc / TNR |")
    print("|" + "---|" * 11)
    rows = []
    for sm in SUBMODELS:
        card = boundary.cards.get(sm.number)
        if card is not None:
            m, t = card.get("metrics", {}), card["training"]
            net, params = "own", str(card["n_parameters"])
            epochs, secs = str(t["epochs"]), f"{t['seconds']:.0f}"
        else:  # mirrored through the partner's network
            m = {kind: evaluate_boundary(boundary, sm.number, os.path.join(
                testsets, f"sm{sm.number:02d}-{kind}.npz"), boundary.margins[sm.number])
                for kind in ("balanced", "uniform")}
            net, params, epochs, secs = f"mirror of {sm.mirror_of}", "-", "-", "-"
        if boundary.margins[sm.number] != boundary.margin:
            net += f" ({100 * boundary.margins[sm.number]:g} cm net)"
        b, u = m.get("balanced", {}), m.get("uniform", {})
        nan = float("nan")
        ref = paper_row(TABLE_VI, sm.number)
        rows.append((b.get("accuracy", nan), b.get("TNR", nan)))
        print(f"| {sm.number} | {net} | {params} | {epochs} | {secs} | "
              f"{b.get('accuracy', nan):.4f} | {b.get('TPR', nan):.4f} | "
              f"{b.get('TNR', nan):.4f} | {u.get('accuracy', nan):.4f} | "
              f"{u.get('false_free_rate', nan):.4f} | {ref[3]:.3f} / {ref[5]:.3f} |")
    acc, tnr = np.mean(rows, axis=0)
    print(f"| mean | | | | | {acc:.4f} | | {tnr:.4f} | | | 0.990 / 0.995 |")
    if args.gamma_margins:
        _print_gamma_margins(boundary, testsets, args.gamma_margins)
    return 0


def _print_gamma_margins(boundary, testsets: str, margins: list[float]) -> None:
    from .learning import gamma_margin_rates
    from .submodels import SUBMODELS

    print("\nValidity margins on Gamma, uniform held-out sets: collided records passed as "
          "valid (Gamma > m) / free records rejected (Gamma <= m)")
    print("| SM | " + " | ".join(f"m = {m:g}" for m in margins) + " |")
    print("|" + "---|" * (len(margins) + 1))
    passed, collided = np.zeros(len(margins)), 0
    for sm in SUBMODELS:
        r = gamma_margin_rates(boundary, sm.number, os.path.join(
            testsets, f"sm{sm.number:02d}-uniform.npz"), margins, boundary.margins[sm.number])
        passed += [x["false_free"] * r["collided"] for x in r["rates"]]
        collided += r["collided"]
        print(f"| {sm.number} | " + " | ".join(
            f"{100 * x['false_free']:.1f} % / {100 * x['rejected_free']:.1f} %"
            for x in r["rates"]) + " |")
    print("| all collided | " + " | ".join(f"{100 * v / collided:.1f} %" for v in passed)
          + " |")


def cmd_bench_dataset(args: argparse.Namespace) -> int:
    from .benchmarks.dataset import run

    return run(_robot(args), records=args.records, seed=args.seed, out=args.out)


def cmd_bench_checkers(args: argparse.Namespace) -> int:
    from .benchmarks.checkers import run

    return run(_robot(args), postures=args.postures, batch=args.batch, seed=args.seed,
               models=args.models, margin=args.margin, out=args.out, plot=args.plot)


def cmd_bench_mesh(args: argparse.Namespace) -> int:
    from .benchmarks.mesh import run

    return run(_robot(args), postures=args.postures, seed=args.seed, out=args.out)


def cmd_bench_ik(args: argparse.Namespace) -> int:
    from .benchmarks.ik import run
    from .ik.pickup import DAMPING

    box_range = pickup_range(args.box_range)
    damping = DAMPING if args.damping is None else args.damping
    run(_robot(args), trials=args.trials, seed=args.seed, solver=args.solver,
        timing_trials=args.timing_trials, models=args.models, model_margin=args.margin,
        gamma_margin=args.gamma_margin, box_range=box_range, damping=damping,
        out=args.out, plot=args.plot, pictures=args.pictures, progress=not args.quiet)
    return 0


def cmd_bench_widths(args: argparse.Namespace) -> int:
    from .benchmarks.widths import run

    run(_robot(args), postures=args.postures, rounds=args.rounds, seed=args.seed,
        out=args.out)
    return 0


def cmd_bench_env(args: argparse.Namespace) -> int:
    from .benchmarks.env import run

    run(episodes=args.episodes, seed=args.seed, timing_episodes=args.timing_episodes,
        margin=args.gamma_margin, models=args.models, model_margin=args.margin,
        out=args.out, plot=args.plot, progress=not args.quiet)
    return 0


def cmd_plan_queries(args: argparse.Namespace) -> int:
    from .planners.queries import (
        generate_near_contact_queries,
        generate_queries,
        save_queries,
    )

    counts = dict(zip(("arms", "upper_body", "whole_body"), args.counts, strict=True))
    robot = _robot(args)
    name = "near_contact_queries.json" if args.near_contact else "plan_queries.json"
    out = _shipped_or_results(robot, args.out, name, args.replace_shipped)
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


def cmd_bench_plan(args: argparse.Namespace) -> int:
    from .benchmarks.plan import run

    run(_robot(args), runs=args.runs, time_limit=args.time, mesh_time_limit=args.mesh_time,
        queries=args.queries, names=args.query, seed=args.seed, resolution=args.resolution,
        out_dir=args.out_dir, progress=not args.quiet, configs=args.configs)
    return 0


def pickup_range(values: list[float] | None):
    from .ik.pickup import BOX_RANGE

    if values is None:
        return BOX_RANGE
    lo_hi = np.asarray(values, dtype=float).reshape(3, 2)
    if np.any(lo_hi[:, 0] > lo_hi[:, 1]):
        raise ValueError(f"--box-range wants x_lo x_hi y_lo y_hi z_lo z_hi, got {values}")
    return tuple(map(tuple, lo_hi))


def cmd_render_posture(args: argparse.Namespace) -> int:
    from .mesh_checker import MeshChecker
    from .postures import POSTURES, posture
    from .sim import save_posture_png

    robot = _robot(args)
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


#: help of options that read the same in every command
_COMMON_HELP = {
    "--seed": "random seed",
    "--submodel": "submodel number, 1 to 10 (paper Table I)",
    "--samples": "uniform postures sampled",
    "--backend": "local worker processes, or Ray tasks",
    "--chunk-size": "records per chunk file (the unit of resuming)",
    "--method": "nn: the paper's network; svm, sparse-svm: its kernel baselines",
    "--max-epochs": "training stops after this many epochs",
    "--max-minutes": "training stops after this many minutes",
    "--methods": "methods to run",
    "--repetitions": "train/test splits (the paper: 5)",
    "--test-size": "test records per split",
    "--submodels": "only these submodels (default: all ten)",
    "--margin": "collided threshold of the models: a model set name (1cm, 3cm) or metres",
    "--joints": "the two joints on the axes",
    "--resolution": "grid points per axis",
    "--mesh-resolution": "grid points per axis of the exact mesh boundary",
    "--models": "shipped model set name or a model folder",
    "--out": "output file",
    "--postures": "postures timed",
    "--quiet": "no progress bar",
}


class _DefaultsFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default, unless it says it already."""

    def _get_help_string(self, action):
        text = action.help or ""
        if ("%(default)" not in text and "default" not in text
                and action.default is not None and action.default is not False
                and action.default is not argparse.SUPPRESS and action.option_strings):
            text += " (default: %(default)s)"
        return text


def _document(parser: argparse.ArgumentParser) -> None:
    """Give every option a help text and every parser the defaults formatter."""
    parser.formatter_class = _DefaultsFormatter
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                _document(sub)
        elif action.help is None and action.option_strings:
            action.help = _COMMON_HELP.get(action.option_strings[0], "")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sca-gym",
        description="Learned self-collision avoidance in joint space for the iCub humanoid.")
    parser.add_argument("--model", default="iCubGazeboV2_5",
                        help="iCub model of icub-models (default: %(default)s)")
    sub = parser.add_subparsers(dest="command", required=True)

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
    p.add_argument("--geometry", choices=("exact", "hand-hull", "hand-box"), default="exact",
                   help="ground-truth collision geometry: exact meshes, or the hands as "
                        "their convex hull or bounding box")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_dataset)

    p = sub.add_parser("train", help="learn a submodel's boundary function Gamma")
    p.add_argument("--submodel", type=int, required=True)
    p.add_argument("--method", choices=("nn", "svm", "sparse-svm"), default="nn")
    p.add_argument("--kernel-size", type=int, default=20000,
                   help="records the svm / sparse-svm is trained on")
    p.add_argument("--data", required=True, help="dataset folder or packed file")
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
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("evaluate", help="metrics of a model on a held-out dataset")
    p.add_argument("--model-dir", required=True, help="model folder (smNN.npz + .json)")
    p.add_argument("--submodel", type=int, required=True)
    p.add_argument("--data", required=True, help="dataset folder or packed file")
    p.add_argument("--margin", type=float, help="truth threshold, m (default: the model's)")
    p.add_argument("--record", help="store the metrics in the model card under this name")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("report", help="the paper's protocol: Tables II and IV-VI")
    p.add_argument("--data-root", default="data/train", help="folder of smNN datasets")
    p.add_argument("--out", default="results", help="folder for report.json, tables.md")
    p.add_argument("--methods", nargs="+", default=["nn", "svm", "sparse-svm"],
                   choices=("nn", "svm", "sparse-svm"))
    p.add_argument("--repetitions", type=int, default=5)
    p.add_argument("--test-size", type=int, default=30000)
    p.add_argument("--kernel-size", type=int, default=20000,
                   help="training rows of the SVM (the budgeted RBF expansion uses all)")
    p.add_argument("--submodels", type=int, nargs="+")
    p.add_argument("--margin", type=float)
    p.add_argument("--max-epochs", type=int, default=400)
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
    p.add_argument("--workers", type=int, default=2)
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
    p.add_argument("--geometry", choices=("exact", "hand-hull", "hand-box"), default="exact",
                   help="ground-truth geometry of the training data (the held-out "
                        "postures are relabelled in it)")
    p.add_argument("--table", action="store_true", help="print the table of OUT and exit")
    p.add_argument("--rescore", action="store_true",
                   help="judge the saved variant networks of OUT on today's held-out sets")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_study)

    p = sub.add_parser("stamp-weights", help="add the weights' SHA-256 to model cards that "
                       "lack one (only for weights known to be the cards' own)")
    p.add_argument("folder", help="model folder (smNN.npz + smNN.json)")
    p.set_defaults(func=cmd_stamp_weights)

    p = sub.add_parser("pack", help="pack a dataset folder into one compact npz file")
    p.add_argument("dataset", help="dataset folder")
    p.add_argument("file", help="output .npz")
    p.set_defaults(func=cmd_pack)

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
    p.add_argument("--margin", default="1cm", help="model set margin (1cm or 3cm)")
    p.add_argument("--gamma-margin", type=float, default=0.0,
                   help="the filter keeps Gamma >= this")
    p.add_argument("--out", help="write the results as JSON here")
    p.add_argument("--plot", help="write a PNG chart here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_bench_env)

    p = bench.add_parser("widths", help="what wider networks cost on the native kernel")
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

    p = sub.add_parser("render-posture", help="PNG of a posture, collided links in red")
    p.add_argument("--posture", default="zero",
                   help="a named posture or comma-separated joint angles (rad)")
    p.add_argument("--threshold", type=float, default=1e-6,
                   help="links closer than this (m) are drawn red (default: contact)")
    p.add_argument("--out", default="posture.png")
    p.set_defaults(func=cmd_render_posture)
    _document(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    np.set_printoptions(precision=4, suppress=True)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"sca-gym: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
