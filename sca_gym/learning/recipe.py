"""The recipe of a shipped model collection, as data, and the run that rebuilds it.

A recipe (``models/<robot>/recipe.json``) says, per submodel, how large its training
dataset is and how it is drawn; which held-out test sets are drawn and how; and, per
model set (``nn-1cm``, ``nn-3cm``), the collided threshold, the submodels and each
one's hidden widths, method and, where a set's network wants other data than the
others', its own training set (``train_of``) and the extra parts it trains on besides
(``extra_of``: datasets drawn around a task's postures). :func:`rebuild` runs it: it generates
every dataset (resuming or growing what is on disk; under ``DATA_ROOT/<train
folder>/smNN``, suffixed ``-<geometry>`` for another geometry than the exact meshes),
packs the test sets, trains each network whose card does not already record the
recipe's configuration on the same data, and records the held-out metrics in the
cards. Interrupted, the same call goes on where it stopped.
"""

from __future__ import annotations

import json
import os
import shlex
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .network import HIDDEN

RECIPE = "recipe.json"


@dataclass(frozen=True)
class Recipe:
    """A parsed ``recipe.json`` (see the shipped one for every field)."""

    #: dataset options of the training sets; "folder": where under DATA_ROOT they go
    #: (default "train"); "size_of": {submodel: size}; "options_of": {submodel: {option:
    #: value}}, any of them (the folder included) for that submodel alone; a set's
    #: "train_of": {submodel: {option: value}} overrides them for that set's network
    train: dict
    tests: dict  #: kind -> dataset options of a held-out set
    sets: dict  #: set name -> {"margin", "submodels", "hidden", "hidden_of", ...}
    geometry: str = "exact"
    #: dataset options of the calibration sets a set's ``false_free_of`` moves Gamma's
    #: zero on (uniform collided postures drawn apart from the held-out sets)
    calibration: dict | None = None
    torch_threads: int | None = None  #: CPU threads torch trains with (None: torch's)
    root: str = ""  #: the recipe's folder: an extra part's anchors ``file`` is under it

    @classmethod
    def read(cls, path: str) -> Recipe:
        from ..io import read_json

        raw = read_json(path, "it is not a readable recipe")
        if raw is None:
            raise ValueError(f"no recipe at {path}")
        missing = {"train", "tests", "sets"} - set(raw)
        if missing:
            raise ValueError(f"{path}: the recipe lacks {sorted(missing)}")
        return cls(raw["train"], raw["tests"], raw["sets"], raw.get("geometry", "exact"),
                   raw.get("calibration"), raw.get("torch_threads"),
                   os.path.dirname(os.path.abspath(path)))

    def train_options(self, number: int, name: str | None = None) -> dict:
        """Dataset options of submodel ``number``'s training set (in set ``name``)."""
        opts = {k: v for k, v in self._train_of(number, name).items() if k != "folder"}
        opts["size"] = int(opts["size"])
        return opts

    def _train_of(self, number: int, name: str | None = None) -> dict:
        opts = {k: v for k, v in self.train.items() if k not in ("size_of", "options_of")}
        if str(number) in self.train.get("size_of", {}):
            opts["size"] = self.train["size_of"][str(number)]
        opts.update(self.train.get("options_of", {}).get(str(number), {}))
        if name is not None:
            opts.update(self.sets[name].get("train_of", {}).get(str(number), {}))
        return opts

    @property
    def suffix(self) -> str:
        """What a data or test-set folder's name takes for the geometry: ``-<geometry>``,
        none for the exact meshes (one folder per geometry)."""
        return "" if self.geometry == "exact" else f"-{self.geometry}"

    def train_folder(self, data_root: str, number: int, name: str | None = None) -> str:
        """The training set's folder: ``DATA_ROOT/<folder>[-<geometry>]/smNN``."""
        folder = self._train_of(number, name).get("folder", "train")
        return os.path.join(data_root, folder + self.suffix, f"sm{number:02d}")

    def testsets_folder(self, root: str) -> str:
        """The packed held-out sets' folder under ``root``: ``testsets[-<geometry>]``."""
        return os.path.join(root, "testsets" + self.suffix)

    def extras(self, name: str, number: int) -> list[dict]:
        """The extra training parts of set ``name``'s network of ``number``: dataset
        options each, with ``folder`` and ``anchors``: how the postures they are drawn
        around are made, ``{"pickup": {"boxes": N, "seed": S, "mirror": bool}}``, or
        ``{"file": PATH}``, anchors kept as data (a dataset's ``anchors.npz``, PATH under
        the recipe's folder)."""
        return [dict(e) for e in self.sets[name].get("extra_of", {}).get(str(number), [])]

    def hidden(self, name: str, number: int) -> tuple[int, ...]:
        spec = self.sets[name]
        return tuple(spec.get("hidden_of", {}).get(str(number), spec.get("hidden", HIDDEN)))

    def method(self, name: str, number: int) -> str:
        """"nn" (joints) or "nn-points" (joints and point distances), per ``method_of``."""
        spec = self.sets[name]
        return spec.get("method_of", {}).get(str(number), spec.get("method", "nn"))

    def restarts(self, name: str, number: int) -> int:
        """Initialisations of set ``name``'s training of ``number`` (``restarts_of``, then
        the set's ``restarts``, default 1; :class:`~sca_gym.learning.TrainConfig`)."""
        spec = self.sets[name]
        return int(spec.get("restarts_of", {}).get(str(number), spec.get("restarts", 1)))

    def tnr(self, name: str, number: int) -> float | None:
        """The validation TNR Gamma's zero is moved to (``tnr_of``, then the set's
        ``tnr``; None: not moved; :mod:`sca_gym.learning.calibration`)."""
        spec = self.sets[name]
        value = spec.get("tnr_of", {}).get(str(number), spec.get("tnr"))
        return None if value is None else float(value)

    def false_free(self, name: str) -> dict[int, float]:
        """{network's submodel: the uniform false-free rate its zero is moved to} of set
        ``name`` (``false_free_of``; :mod:`sca_gym.learning.false_free`)."""
        rates = {int(k): float(v) for k, v in self.sets[name].get("false_free_of", {}).items()}
        if rates and self.calibration is None:
            raise ValueError(f"set {name} moves Gamma's zero to a false-free rate "
                             "(false_free_of), but the recipe has no \"calibration\" "
                             "datasets to measure it on")
        return rates

    def calibration_folder(self, data_root: str, number: int) -> str:
        """Submodel ``number``'s calibration set: ``DATA_ROOT/calibration[-<geometry>]/smNN``."""
        return os.path.join(data_root, "calibration" + self.suffix, f"sm{number:02d}")

    def point_pairs(self, name: str, number: int) -> list[str] | None:
        """The named point distances of an nn-points network (None: all 169)."""
        return self.sets[name].get("point_pairs_of", {}).get(str(number))

    def networks(self, name: str) -> dict[str, dict]:
        """{"K": {"method", "hidden", "point_pairs"[, "points_geometry", "restarts", "tnr"]}}:
        set ``name``'s network of each of its trained submodels and how it trains
        (``sca-gym report --recipe`` runs Table VI on them, and merges rows per
        submodel); a points network's points sit on the recipe geometry's shapes."""
        out = {}
        for k in self.sets[name]["submodels"]:
            method = self.method(name, k)
            out[str(k)] = {"method": method, "hidden": list(self.hidden(name, k)),
                           "point_pairs": self.point_pairs(name, k)}
            if method == "nn-points" and self.geometry != "exact":
                out[str(k)]["points_geometry"] = self.geometry
            if self.restarts(name, k) != 1:  # (absent at 1: earlier reports compare)
                out[str(k)]["restarts"] = self.restarts(name, k)
            if self.tnr(name, k) is not None:
                out[str(k)]["tnr"] = self.tnr(name, k)
        return out

    def tested(self) -> list[int]:
        """Submodels with held-out sets: the trained ones and the mirrored ones."""
        return sorted({k for spec in self.sets.values()
                       for k in (*spec["submodels"], *spec.get("mirrored", []))})


def _dataset_args(options: dict) -> list[str]:
    """``sca-gym dataset`` options equivalent to ``options`` (for the cards)."""
    out = []
    for k, v in options.items():
        flag = "--" + k.replace("_", "-")
        if v is True:
            out.append(flag)
        elif isinstance(v, tuple | list):
            out += [flag, *map(str, v)]
        elif v not in (False, None):
            out += [flag, str(v)]
    return out


def _config(number: int, options: dict, geometry: str):
    from ..dataset import DatasetConfig

    opts = dict(options)
    if opts.pop("uniform", False):
        opts["ratios"] = None
    return DatasetConfig(submodel=number, geometry=geometry, **opts)


def _anchor_command(spec: dict, path: str) -> list[str]:
    opts = spec["pickup"]
    return ["sca-gym", "pickup-postures", "--boxes", str(opts["boxes"]), "--seed",
            str(opts["seed"]), *(["--mirror"] if opts.get("mirror") else []), "--out", path]


def _extra_part(recipe: Recipe, robot, data_root: str, number: int, extra: dict,
                workers: int, progress: bool, log, postures) -> tuple[str, list[list[str]]]:
    """Generate (or resume) one extra training part; its folder, and the commands that
    make it by hand."""
    from ..dataset import generate_dataset
    from ..dataset.anchors import anchor_features, digest, read_anchor_file
    from ..submodels import submodel

    opts = {k: v for k, v in extra.items() if k not in ("folder", "anchors")}
    folder = os.path.join(data_root, extra["folder"] + recipe.suffix, f"sm{number:02d}")
    spec = extra["anchors"]
    if "file" in spec:  # anchors kept as data beside the recipe
        anchors_file = os.path.join(recipe.root, spec["file"])
        anchors = read_anchor_file(anchors_file, submodel(number).dim)
        commands = []
    else:
        if postures is None:
            raise ValueError("this recipe draws training parts around postures (extra_of); "
                             "rebuild needs postures=, the function that makes them "
                             "(sca-gym rebuild passes sca_gym.ik.pickup.recipe_postures)")
        anchors = anchor_features(robot, submodel(number), postures(robot, spec))
        anchors_file = os.path.join(data_root, "anchors", f"{extra['folder']}.npy")
        commands = [_anchor_command(spec, anchors_file)]
    if "spread" in opts:
        opts["spread"] = tuple(opts["spread"])
    config = _config(number, {**opts, "around": digest(anchors)}, recipe.geometry)
    generate_dataset(config, folder, workers=workers, progress=progress, log=log,
                     anchors=anchors)
    return folder, [*commands, ["sca-gym", "dataset", "--submodel", str(number),
                                *_dataset_args(opts), "--around", shown_path(anchors_file),
                                "--out", folder]]


def shown_path(path: str) -> str:
    """``path`` as a card shows it: relative to the working directory when under it (no
    machine's absolute path in a shipped card)."""
    rel = os.path.relpath(path)
    return path if rel.startswith("..") else rel


def judges(config, margin: float) -> bool:
    """Whether a held-out set drawn with ``config`` judges a network at ``margin``: a
    set of collided postures only (ratios 1, 0, 0: uniform postures kept while they
    collide) holds those below its own margin, a biased sample of any wider one's."""
    only_collided = config.ratios is not None and not any(config.ratios[1:])
    return not only_collided or margin <= config.margin


def _up_to_date(card_path: str, config: dict, data_hash: str, method: str = "nn",
                pairs: list[str] | None = None, geometry: str = "exact") -> bool:
    if not os.path.exists(card_path):
        return False
    with open(card_path) as fh:
        card = json.load(fh)
    t = card.get("training", {})
    architecture = card.get("architecture", {})
    if method == "nn-points" and (
            pairs is not None and architecture.get("point_pairs") != list(pairs)
            or architecture.get("points_geometry", "exact") != geometry):
        return False  # other distances, or points on other shapes (older cards: exact)
    trained = t.get("config", {})
    return (card.get("method") == method
            and trained.get("hidden") == list(config["hidden"])
            and trained.get("seed") == config["seed"]
            and trained.get("restarts", 1) == config.get("restarts", 1)
            and trained.get("tnr") == config.get("tnr")
            and card.get("dataset", {}).get("content_hash") == data_hash)


def _options_besides_defaults(config, recipe: Recipe) -> list[str]:
    """The ``sca-gym train`` options that reproduce ``config`` where it is not the
    defaults, and the recipe's torch threads (a training is deterministic per seed and
    thread count)."""
    from .train import TrainConfig

    default = TrainConfig()
    flags = [(f"--{name.replace('_', '-')}", getattr(config, name))
             for name in ("seed", "max_epochs", "max_minutes", "restarts", "tnr")
             if getattr(config, name) != getattr(default, name)]
    if recipe.torch_threads:
        flags.append(("--threads", recipe.torch_threads))
    # (whole numbers without a trailing ".0", and every digit of the others)
    return [part for flag, value in flags
            for part in (flag, str(int(value)) if float(value).is_integer() else str(value))]


def calibration_sets(recipe: Recipe, name: str, data_root: str, only: list[int] | None,
                     workers: int = 2, progress: bool = True,
                     log: Callable[[str], None] = print) -> tuple[dict[int, float],
                                                                  dict[int, str]]:
    """Set ``name``'s false-free rates ({network: rate}, for the submodels ``only``)
    and the calibration sets of the submodels those networks serve ({submodel:
    folder}), generated or resumed under ``data_root``."""
    from ..dataset import generate_dataset
    from .false_free import served

    rates = {k: r for k, r in recipe.false_free(name).items() if only is None or k in only}
    mirrored = recipe.sets[name].get("mirrored", [])
    folders = {}
    for m in sorted({m for k in rates for m in served(k, mirrored)}):
        folders[m] = recipe.calibration_folder(data_root, m)
        generate_dataset(_config(m, recipe.calibration, recipe.geometry), folders[m],
                         workers=workers, progress=progress, log=log)
    return rates, folders


def rebuild(recipe_path: str, out: str, data_root: str = "data", workers: int = 2,
            max_minutes: float = 15.0, progress: bool = True,
            log: Callable[[str], None] = print, only: list[int] | None = None,
            postures: Callable[[object, dict], np.ndarray] | None = None) -> dict:
    """Run the recipe: datasets under ``data_root``, model sets and packed test sets
    under ``out`` (``only``: for these submodels alone). Returns ``{set name:
    {submodel: card}}``. ``postures(robot, spec)``: the postures (N, 29) an extra part
    is drawn around, from its ``anchors`` spec (the IK's
    :func:`sca_gym.ik.pickup.recipe_postures`; needed only by recipes with
    ``extra_of``)."""
    from ..boundary.boundary import SET_FILE
    from ..dataset import generate_dataset, load_dataset, load_datasets, pack_dataset
    from ..io import write_json
    from ..robot import ICub
    from .evaluate import evaluate_model
    from .false_free import calibrate_folder
    from .model import load_model, model_files
    from .train import TrainConfig, train_model

    recipe = Recipe.read(recipe_path)
    if recipe.torch_threads:  # training is deterministic per seed and thread count
        import torch

        torch.set_num_threads(recipe.torch_threads)
    robot = ICub()
    suffix = recipe.suffix
    tests_dir = recipe.testsets_folder(out)
    os.makedirs(tests_dir, exist_ok=True)
    keep = (lambda k: True) if only is None else (lambda k: k in only)
    generated: set[str] = set()
    hashes: dict[tuple[str, ...], str] = {}  # training parts: their content hash
    train_sets: dict[tuple[str, str], tuple[list[str], str, list]] = {}  # (set, k): parts,
    # their content hash, the commands of the extra parts
    for name, spec in recipe.sets.items():
        for k in filter(keep, spec["submodels"]):
            folder = recipe.train_folder(data_root, k, name)
            if folder not in generated:
                generate_dataset(_config(k, recipe.train_options(k, name), recipe.geometry),
                                 folder, workers=workers, progress=progress, log=log)
                generated.add(folder)
            parts, commands = [folder], []
            for extra in recipe.extras(name, k):
                part, made_by = _extra_part(recipe, robot, data_root, k, extra, workers,
                                            progress, log, postures)
                parts.append(part)
                commands += made_by
            if tuple(parts) not in hashes:
                hashes[tuple(parts)] = load_datasets(parts).content_hash
            train_sets[name, str(k)] = (parts, hashes[tuple(parts)], commands)
    for k in filter(keep, recipe.tested()):
        for kind, options in recipe.tests.items():
            packed = os.path.join(tests_dir, f"sm{k:02d}-{kind}.npz")
            config = _config(k, options, recipe.geometry)
            if os.path.exists(packed):
                diff = config.differences(load_dataset(packed).config)
                if diff:
                    raise ValueError(f"{packed} was drawn with other options than the "
                                     f"recipe's ({'; '.join(diff)}); move it away")
                continue
            src = os.path.join(data_root, "test" + suffix, f"sm{k:02d}-{kind}")
            generate_dataset(config, src, workers=workers, progress=progress, log=log)
            pack_dataset(load_dataset(src), packed)
    cards: dict = {}
    for name, spec in recipe.sets.items():
        target = os.path.join(out, name)
        margin = float(spec["margin"])
        described = {k: spec[k] for k in ("mirrored", "fallback", "why") if k in spec}
        if described:  # what Boundary.load reads besides the networks
            os.makedirs(target, exist_ok=True)
            write_json({"margin_m": margin, **described}, os.path.join(target, SET_FILE))
        for k in filter(keep, spec["submodels"]):
            parts, data_hash, extra_commands = train_sets[name, str(k)]
            data = parts[0]
            config = TrainConfig(seed=int(spec.get("seed", 0)), hidden=recipe.hidden(name, k),
                                 max_epochs=int(spec.get("max_epochs", 400)),
                                 max_minutes=float(spec.get("max_minutes", max_minutes)),
                                 restarts=recipe.restarts(name, k), tnr=recipe.tnr(name, k))
            card_path = model_files(target, k)[1]
            method, pairs = recipe.method(name, k), recipe.point_pairs(name, k)
            if not _up_to_date(card_path, config.to_dict(), data_hash, method, pairs,
                               recipe.geometry):
                command = shlex.join(["sca-gym", "train", "--submodel", str(k), "--data", *parts,
                                      "--method", method, "--margin", str(margin), "--hidden",
                                      *map(str, config.hidden),
                                      *(["--point-pairs", *pairs] if pairs else []),
                                      *_options_besides_defaults(config, recipe),
                                      "--out", target])
                log(f"{name}: training submodel {k} ({method}, "
                    f"{'-'.join(map(str, config.hidden))})")
                train_model(parts, target, method=method, margin=margin, config=config,
                            command=command, progress=progress, submodel=k,
                            point_pairs=pairs)
            model = load_model(target, k, robot)
            truths = {"": margin, **{f"_truth_{t * 100:g}cm": t
                                     for t in spec.get("also_judged_at", [])}}
            for kind, options in recipe.tests.items():
                for tag, at in truths.items():
                    if not judges(_config(k, options, recipe.geometry), at):
                        continue
                    model.card["metrics"][kind + tag] = evaluate_model(
                        model, os.path.join(tests_dir, f"sm{k:02d}-{kind}.npz"), at)
            model.card["recipe"] = {"file": os.path.basename(recipe_path), "set": name,
                                    "dataset_command": shlex.join(
                                        ["sca-gym", "dataset", "--submodel", str(k),
                                         *_dataset_args(recipe.train_options(k, name)),
                                         *_dataset_args({"geometry": recipe.geometry}
                                                        if suffix else {}),
                                         "--out", data]),
                                    **({"extra_commands": [shlex.join(c) for c in
                                                           extra_commands]}
                                       if extra_commands else {})}
            write_json(model.card, card_path)
            cards.setdefault(name, {})[k] = model.card
        rates, calibration = calibration_sets(recipe, name, data_root, only, workers,
                                              progress, log)
        for k in calibrate_folder(target, rates, calibration, spec.get("mirrored", []),
                                  robot, log=log, command=shlex.join(
                                      ["sca-gym", "calibrate", "--recipe", shown_path(recipe_path),
                                       "--set", name, "--model-dir", shown_path(target)])):
            cards[name][k] = load_model(target, k, robot).card  # zero moved, rescored
    return cards
