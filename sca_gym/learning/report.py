"""``sca-gym report``: the paper's protocol and Tables II, IV, V and VI for our iCub.

For each submodel and method, ``repetitions`` times (paper: 5), the submodel's dataset
is reshuffled with the repetition's seed and split into a test part and a training
part; the model is trained on the training part (the SVM on a subset of it, whose size
is reported; the budgeted RBF expansion, like the paper's CPSP, on all of it) and
scored on the test part. Reported: mean and standard deviation of accuracy, TPR, TNR,
TN, TP, FN, FP (negative = collided), parameters, training time and evaluation time,
beside the paper's figures.

The networks are the paper's 50-30-10 on joints unless ``networks`` names another per
submodel, as a recipe's model set does (:meth:`sca_gym.learning.recipe.Recipe.networks`):
its widths, and for ``nn-points`` the point distances, scaled on each split's training
part alone.
"""

from __future__ import annotations

import json
import os
import time

import numpy as np
from tqdm import tqdm

from ..dataset import load_dataset
from ..io import read_json, write_json, write_text
from ..submodels import SUBMODELS
from . import paper
from .evaluate import median_eval_seconds
from .kernel import fit_kernel, grid_search_svm
from .metrics import confusion
from .train import TrainConfig, train_network

METHODS = ("nn", "svm", "sparse-svm")
HELD_OUT_KEYS = ("accuracy", "TPR", "TNR")  #: a split's scores on a held-out set
_TABLES = {"nn": ("VI", paper.TABLE_VI), "svm": ("IV", paper.TABLE_IV),
           "sparse-svm": ("V", paper.TABLE_V)}


def _one(method: str, x, y, train, test, seed: int, kernel_size: int, hyper: dict | None,
         config: TrainConfig, points: tuple | None = None, held_out: dict | None = None):
    """One split: train on ``train``, score on ``test`` and on each held-out set
    ``held_out[kind] = (features, collided)`` too. ``points``: an nn-points network's
    unscaled :class:`PointsNetwork` and the distances (N, D + S) of all rows."""
    t = time.perf_counter()
    fit_rows, fit_x = train, x[train]
    if method == "nn":
        config = TrainConfig(**{**config.to_dict(), "seed": seed})
        if points is None:
            model, _ = train_network(fit_x, y[train], config)
            network = model
        else:  # scaled on the training rows; their inputs stay known for the accuracy
            unscaled, d = points
            model = unscaled.scaled_by(d[train])
            fit_x = model.inputs_of(fit_x, d[train])
            model.network, _ = train_network(fit_x, y[train], config)
            network = model.network
    else:  # the SVM on a subset (its cost grows ~n^2); the budgeted one on all rows
        fit_rows = train[:kernel_size] if method == "svm" else train
        model, _ = fit_kernel(method, x[fit_rows], y[fit_rows], hyper["C"], hyper["gamma"],
                              seed)
        network, fit_x = model, x[fit_rows]
    seconds = time.perf_counter() - t
    m = confusion(y[test], model.gamma(x[test]))
    m["train_accuracy"] = confusion(y[fit_rows], network.gamma(fit_x))["accuracy"]
    for kind, (xh, yh) in (held_out or {}).items():
        scored = confusion(yh, model.gamma(xh))
        m.update({f"{kind}_{key}": scored[key] for key in HELD_OUT_KEYS})
    m.update({"train_seconds": seconds, "train_samples": int(len(fit_rows)),
              "n_parameters": model.n_parameters,
              "eval_ms_per_posture": 1e3 * median_eval_seconds(model.gamma, x[test])})
    if method != "nn":
        m["n_sv"] = int(len(model.coef))
    return m


def _settings(repetitions, test_size, kernel_size, margin, config, networks,
              held_out) -> dict:
    settings = {"repetitions": repetitions, "test_size": test_size,
                "kernel_size": kernel_size, "margin": margin, "train_config": config.to_dict()}
    if networks is not None:  # absent for the paper's networks: older reports compare
        settings["networks"] = networks
    if held_out:
        settings["held_out"] = sorted({kind for sets in held_out.values() for kind in sets})
    return json.loads(json.dumps(settings))  # as it reads back from report.json


def _resume(path: str, settings: dict) -> dict:
    """The results of an earlier run into the same folder, or a fresh skeleton; an
    earlier run with other settings is refused rather than mixed in."""
    results = read_json(path, "move it away to start the report afresh")
    if results is None:
        return {**settings, "submodels": {}}
    diff = _differing(settings, results)
    if diff:
        raise ValueError(f"{path} holds a report run with other settings ({', '.join(diff)}"
                         f" differ); pass another --out or delete it to start afresh")
    return results


def _differing(settings: dict, results: dict) -> list[str]:
    """The keys of ``settings`` whose values ``results`` does not share."""
    return sorted(k for k in settings if results.get(k) != settings[k])


def _summarise(reps: list[dict]) -> dict:
    keys = [k for k in reps[0] if isinstance(reps[0][k], int | float)]
    return {"mean": {k: float(np.mean([m[k] for m in reps])) for k in keys},
            "std": {k: float(np.std([m[k] for m in reps])) for k in keys},
            "runs": reps}


def run_report(data_root: str, out_dir: str, methods: tuple[str, ...] = METHODS,
               repetitions: int = 5, test_size: int = 30000, kernel_size: int = 20000,
               submodels: tuple[int, ...] | None = None, margin: float | None = None,
               config: TrainConfig | None = None, networks: dict | None = None,
               folders: dict[int, str] | None = None,
               held_out: dict[int, dict[str, str]] | None = None) -> dict:
    """Run the protocol on ``data_root/smNN`` datasets; write ``report.json`` and
    ``tables.md`` to ``out_dir``; return the results.

    ``networks``: {"K": {"method": "nn" | "nn-points", "hidden": widths, "point_pairs":
    names | None}} for submodel K's network (default: the paper's); ``folders``: {K:
    dataset folder} instead of ``data_root/smNN``; ``held_out``: {K: {kind: packed
    set}}, held-out sets of the same ground truth that each split's model is scored on
    besides its test part (``<kind>_accuracy``, ``_TPR``, ``_TNR``).

    ``report.json`` is rewritten after every repetition, and a rerun into the same
    folder with the same settings resumes: finished repetitions are kept, not redone."""
    config = config or TrainConfig()
    unknown = set(methods) - set(METHODS)
    if unknown:
        raise ValueError(f"unknown methods {sorted(unknown)}; use {METHODS}")
    numbers = submodels or tuple(sm.number for sm in SUBMODELS)
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, "report.json")
    results = _resume(path, _settings(repetitions, test_size, kernel_size, margin, config,
                                      networks, held_out))
    for k in numbers:
        entry = results["submodels"].setdefault(str(k), {})
        if all(len(entry.get(m, {}).get("runs", ())) == repetitions for m in methods):
            continue
        data = load_dataset((folders or {}).get(k) or os.path.join(data_root, f"sm{k:02d}"))
        y = data.collided(margin)
        x = data.features
        if len(x) <= test_size:
            raise ValueError(f"submodel {k}: {len(x)} records, not more than the test size "
                             f"{test_size}")
        if entry.setdefault("records", len(x)) != len(x):
            raise ValueError(f"submodel {k}: {path} was computed on {entry['records']} "
                             f"records, the dataset now has {len(x)}; pass another --out")
        entry["dim"] = x.shape[1]
        spec = (networks or {}).get(str(k), {})
        own = {key: (tuple(v) if key == "hidden" else v) for key, v in spec.items()
               if key in ("hidden", "restarts", "tnr")}  # the set's training of this one
        config_k = TrainConfig(**{**config.to_dict(), **own}) if own else config
        held = {kind: _held_out_set(p, data, margin)
                for kind, p in (held_out or {}).get(k, {}).items()}
        points = None
        if "nn" in methods and spec.get("method", "nn") == "nn-points":
            unscaled = _unscaled_points(k, data, spec.get("point_pairs"))
            points = unscaled, unscaled.distances_of(x)  # once: the splits scale them
        for method in methods:
            hyper = None
            if method != "nn":
                hyper = entry.get("svm_hyper") or grid_search_svm(x, y, seed=0)
                entry["svm_hyper"] = {kk: v for kk, v in hyper.items() if kk != "grid"}
            reps = entry.get(method, {}).get("runs", [])
            for r in tqdm(range(len(reps), repetitions), desc=f"SM{k} {method}",
                          leave=False):
                perm = np.random.default_rng(r).permutation(len(x))
                reps.append(_one(method, x, y, perm[test_size:], perm[:test_size], r,
                                 kernel_size, hyper, config_k,
                                 points if method == "nn" else None, held))
                entry[method] = _summarise(reps)
                write_json(results, path)
    write_text(tables_markdown(results, methods), os.path.join(out_dir, "tables.md"))
    return results


def run_set_report(recipe_path: str, name: str, data_root: str, out_dir: str,
                   submodels: tuple[int, ...] = (), margin: float | None = None,
                   held_out_folder: str | None = None, repetitions: int = 5,
                   test_size: int = 30000, config: TrainConfig | None = None) -> dict:
    """:func:`run_report` of recipe ``recipe_path``'s model set ``name`` (Table VI of its
    networks): the set's networks, its datasets under ``data_root`` (as ``sca-gym
    rebuild`` puts them), its margin (unless ``margin``), and each split scored on the
    recipe's held-out sets in ``held_out_folder`` (default: the recipe's folder)."""
    from .recipe import Recipe

    recipe = Recipe.read(recipe_path)
    if name not in recipe.sets:
        raise ValueError(f"--set names none of {recipe_path}'s model sets "
                         f"({', '.join(recipe.sets)})")
    spec = recipe.sets[name]
    numbers = tuple(submodels or spec["submodels"])
    untrained = sorted(set(numbers) - set(spec["submodels"]))
    if untrained:
        raise ValueError(f"the set {name} trains no network of submodels {untrained}")
    extra = [k for k in numbers if recipe.extras(name, k)]
    if extra:
        raise ValueError(f"the set {name}'s networks of {extra} train on extra parts "
                         f"besides their dataset; Table VI splits one dataset")
    if recipe.torch_threads:  # as the recipe's networks were trained
        import torch

        torch.set_num_threads(recipe.torch_threads)
    tests = recipe.testsets_folder(held_out_folder or recipe.root)
    held_out = {k: {kind: os.path.join(tests, f"sm{k:02d}-{kind}.npz")
                    for kind in recipe.tests} for k in numbers}
    missing = [p for sets in held_out.values() for p in sets.values() if not os.path.exists(p)]
    if missing:
        raise ValueError(f"no held-out set {missing[0]}: `sca-gym rebuild --recipe "
                         f"{recipe_path}` makes them, or pass --held-out")
    return run_report(data_root, out_dir, methods=("nn",), repetitions=repetitions,
                      test_size=test_size, submodels=numbers,
                      margin=spec["margin"] if margin is None else margin, config=config,
                      networks=recipe.networks(name), held_out=held_out,
                      folders={k: recipe.train_folder(data_root, k, name) for k in numbers})


def _held_out_set(path: str, data, margin: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Features and collided labels of a held-out set, refused unless it is of the
    training data's submodel and ground-truth geometry."""
    held = load_dataset(path)
    mine, theirs = data.config, held.config
    if (theirs.submodel, theirs.geometry) != (mine.submodel, mine.geometry):
        raise ValueError(f"{path} holds submodel {theirs.submodel} in geometry "
                         f"{theirs.geometry!r}, the training data submodel {mine.submodel} "
                         f"in {mine.geometry!r}: their scores do not compare")
    return held.features, held.collided(mine.margin if margin is None else margin)


def _unscaled_points(number: int, data, names: list[str] | None):
    """The unscaled :class:`PointsNetwork` of submodel ``number`` with the named
    distances (None: all point pairs), for the robot the dataset was drawn from, on the
    collision shapes of its geometry (as :func:`sca_gym.learning.train.train_model`)."""
    from ..link_points import PointDistances
    from ..robot import ICub
    from .points_network import PointsNetwork

    robot, geometry = ICub(data.config.robot), data.config.geometry
    if names is None:
        return PointsNetwork.unscaled(number, robot, geometry=geometry)
    named = PointDistances.named(robot, number, list(names), geometry)
    return PointsNetwork.unscaled(number, robot, named.pairs, named.segment_pairs,
                                  geometry)


def merge_reports(paths: list[str], out_dir: str, replace: bool = False) -> dict:
    """One report from several ``report.json`` files run with the same settings (the
    protocol split over cores or runs: one run per method or per submodel range);
    write ``report.json`` and ``tables.md`` (with every method found) to ``out_dir``.

    A recipe set's reports record its networks (``networks``); they need to agree only
    on the submodels each file holds, so that a submodel re-run with another network
    merges with the others' earlier runs, its row under its own network. With
    ``replace``, a submodel in a later file replaces its rows (and network) from the
    earlier ones: a re-run that supersedes a merged report's row.

    A training's cap (``train_config.max_minutes``) is a budget, not the protocol:
    files of other caps merge, and then each submodel records the cap its runs had
    (``max_minutes``), which a merged report merges again by.

    Raises ValueError on differing settings, or (without ``replace``) on a submodel and
    method present in two files with different runs or networks."""
    merged: dict | None = None
    networks: dict = {}
    caps: dict = {}  # submodel: the cap of the file its rows come from
    for path in paths:
        results = read_json(path, "")
        if results is None:
            raise ValueError(f"{path}: no such report")
        settings = {k: v for k, v in results.items() if k != "submodels"}
        settings["networks"] = "networks" in results  # (compared below, per submodel)
        config = dict(settings["train_config"])
        cap = config.pop("max_minutes", None)
        settings["train_config"] = config
        if merged is None:
            first, first_config = settings, results["train_config"]
            merged = {**settings, "submodels": {}}
        elif settings != first:
            diff = _differing(settings, first)
            raise ValueError(f"{path} was run with other settings than {paths[0]} "
                             f"({', '.join(diff)} differ): its results are not comparable")
        for k in results["submodels"] if "networks" in results else ():
            spec = results["networks"].get(k)
            if k in networks and networks[k] != spec and not replace:
                raise ValueError(f"submodel {k}: {path} ran another network than an earlier "
                                 f"file; merge the runs of one network (or --replace)")
            networks[k] = spec
        for k, entry in results["submodels"].items():
            entry = dict(entry)
            k_cap = entry.pop("max_minutes", cap)  # (a merged report's, per submodel)
            if replace or k not in caps or caps[k] == k_cap:
                caps[k] = k_cap
            else:
                raise ValueError(f"submodel {k}: {path} ran under another training cap "
                                 f"than an earlier file; merge the runs of one cap")
            if replace:
                merged["submodels"][k] = entry
                continue
            into = merged["submodels"].setdefault(k, {})
            for key, value in entry.items():
                if key in into and into[key] != value and key in METHODS:
                    raise ValueError(f"submodel {k}, {key}: {path} has other runs than an "
                                     f"earlier file; merge one run of each")
                into.setdefault(key, value)
    if merged is None:
        raise ValueError("no reports to merge")
    if len(set(caps.values())) <= 1:  # one cap: as the runs recorded it
        merged["train_config"] = first_config if "max_minutes" in first_config else {
            **first_config, "max_minutes": next(iter(caps.values()), None)}  # (merged ones)
    else:
        for k, entry in merged["submodels"].items():
            entry["max_minutes"] = caps[k]
    if merged["networks"]:  # (in its place among the settings)
        merged["networks"] = dict(sorted(networks.items(), key=lambda kv: int(kv[0])))
    else:
        del merged["networks"]
    merged["submodels"] = dict(sorted(merged["submodels"].items(), key=lambda kv: int(kv[0])))
    methods = tuple(m for m in METHODS if any(m in e for e in merged["submodels"].values()))
    os.makedirs(out_dir, exist_ok=True)
    write_json(merged, os.path.join(out_dir, "report.json"))
    write_text(tables_markdown(merged, methods), os.path.join(out_dir, "tables.md"))
    return merged


def _method_rows(results: dict, method: str, table):
    """(submodel, entry, mean, std, the paper's row or None) of each submodel that
    ``method`` ran on."""
    for k, entry in results["submodels"].items():
        if method in entry:
            yield (k, entry, entry[method]["mean"], entry[method]["std"],
                   paper.paper_row(table, int(k)))


def _reference(row) -> dict:
    """The paper's figures of a table row by column name ({} without a row)."""
    return dict(zip(paper.COLUMNS, row[-7:], strict=True)) if row else {}


def _cell(mu: dict, sd: dict, key: str, ref: float | None = None) -> str:
    """``mean ± std`` of ``key``, then `` / paper`` where the paper has it."""
    return f"{mu[key]:.3f} ± {sd[key]:.3f}" + (f" / {ref:.3f}" if ref is not None else "")


def _held_out_table(results: dict, method: str, table, number: str) -> list[str]:
    """Each split's model on the held-out sets (mean ± std), beside the paper's test
    figures; the mean over the submodels last."""
    kinds = results.get("held_out", [])
    if not kinds:
        return []
    lines = [f"### Table {number} ({method}), the splits' models on the held-out sets: "
             f"ours (mean ± std over {results['repetitions']} splits) / paper's test", "",
             "| SM | " + " | ".join(f"{kind} {key}" for kind in kinds
                                    for key in HELD_OUT_KEYS) + " |",
             "|---|" + "---|" * (len(kinds) * len(HELD_OUT_KEYS))]
    means = {}
    for k, _, mu, sd, row in _method_rows(results, method, table):
        ref = _reference(row)
        cells = []
        for kind in kinds:
            for key in HELD_OUT_KEYS:
                name = f"{kind}_{key}"
                means.setdefault(name, []).append(mu[name])
                cells.append(_cell(mu, sd, name, ref.get(key)))
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    lines += ["| mean | " + " | ".join(f"{np.mean(means[f'{kind}_{key}']):.3f}"
                                       for kind in kinds for key in HELD_OUT_KEYS) + " |", ""]
    return lines


def tables_markdown(results: dict, methods: tuple[str, ...]) -> str:
    """Tables IV-VI (per method) and II (summary), ours beside the paper's."""
    lines = []
    for method in methods:
        number, table = _TABLES[method]
        lines += [f"### Table {number} ({method}): ours (mean ± std over "
                  f"{results['repetitions']} splits) / paper", "",
                  "| SM | dim | train rows | params | train s | train acc | test acc | TPR "
                  "| TNR | TN | TP | FN | FP |", "|" + "---|" * 13]
        caps = {}  # (merged runs of other caps: each submodel's)
        for k, entry, mu, sd, row in _method_rows(results, method, table):
            ref = _reference(row)
            lines.append(f"| {k} | {entry['dim']} | {mu['train_samples']:.0f} | "
                         f"{mu['n_parameters']:.0f} | {mu['train_seconds']:.0f} | "
                         f"{_cell(mu, sd, 'train_accuracy', row[-8] if row else None)} | "
                         + " | ".join(_cell(mu, sd, c, ref.get(c)) for c in paper.COLUMNS)
                         + " |")
            if "max_minutes" in entry:
                caps[k] = entry["max_minutes"]
        if caps:
            lines += ["", "Training cap per network (minutes): "
                      + ", ".join(f"{k}: {v:g}" for k, v in caps.items()) + "."]
        lines.append("")
        lines += _held_out_table(results, method, table, number)
    lines += ["### Table II: sums / averages over the ten submodels (ours / paper)", "",
              "| | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    col = {"nn": 2, "svm": 0, "sparse-svm": 1}
    agg = {}
    for method in methods:
        rows = [e[method]["mean"] for e in results["submodels"].values() if method in e]
        agg[method] = {
            "model size (doubles)": sum(r["n_parameters"] for r in rows),
            "total training time (s)": sum(r["train_seconds"] for r in rows),
            "avg accuracy": np.mean([r["accuracy"] for r in rows]),
            "avg TPR": np.mean([r["TPR"] for r in rows]),
            "avg TNR": np.mean([r["TNR"] for r in rows]),
            "evaluation time (ms)": sum(r["eval_ms_per_posture"] for r in rows),
        }
    for key, ref in paper.TABLE_II.items():
        cells = []
        for method in methods:
            v = agg[method][key]
            cells.append((f"{v:.3f}" if isinstance(v, float) and v < 10 else f"{v:.0f}")
                         + f" / {ref[col[method]]}")
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
