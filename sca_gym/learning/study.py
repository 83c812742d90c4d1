"""The factor study: what carries the gap between our boundary networks and the paper's.

One *variant* changes one factor of today's training setting (the shipped models: the
submodel's 300k perturbation-balanced records, collided below 1 cm, the paper's
50-30-10 network) and is judged on the same held-out sets as the shipped models. Each
variant is one JSON file (``<out>/sm<NN>-<name>.json``) and its network
(``sm<NN>-<name>.npz``), so a study is resumable, its table (:func:`study_table`) is made
from whatever variants have finished, and :func:`rescore` judges the saved networks
again on held-out sets made since.

Metrics, for a truth threshold t (the variant's collided threshold) and Gamma = 0:

* accuracy, TPR (free called free: the paper's positive class) and TNR (collided called
  collided), as in the model cards;
* the accuracy per distance bucket: collided (d < t), near (t <= d < 5 cm), free
  (d >= 5 cm), which says where a network errs.

A variant with another ground-truth geometry (hands as envelopes) is trained on data
labelled in that geometry and judged on the same held-out postures relabelled in it
(:func:`relabelled`, cached beside the results), and also against the exact meshes
(``tests_vs_exact``): how conservative the envelope is.
"""

from __future__ import annotations

import glob
import json
import os
import time
from dataclasses import asdict, dataclass

import numpy as np

from ..io import write_json, write_npz
from ..labels import NEAR
from .evaluate import bucket_masks
from .train import TrainConfig, train_network


@dataclass(frozen=True)
class Variant:
    """One training setting: ``records`` of ``data`` (in chunk order; None: all), labels
    ``distance < threshold``, hidden widths ``hidden``."""

    name: str
    submodel: int
    data: str
    records: int | None = 300_000
    threshold: float = 0.01
    hidden: tuple[int, ...] = (50, 30, 10)
    seed: int = 0
    max_minutes: float = 15.0
    max_epochs: int = 400
    geometry: str = "exact"


def bucket_metrics(gamma: np.ndarray, distance: np.ndarray, threshold: float,
                   near: float = NEAR) -> dict:
    """Accuracy, TPR, TNR and per-bucket accuracy of ``gamma`` against distances."""
    collided = distance < threshold
    right = (gamma <= 0) == collided
    out = {"samples": int(len(gamma)), "accuracy": float(right.mean()),
           "TPR": float(right[~collided].mean()) if (~collided).any() else float("nan"),
           "TNR": float(right[collided].mean()) if collided.any() else float("nan")}
    for name, mask in bucket_masks(distance, threshold, near).items():
        out[f"{name}_n"] = int(mask.sum())
        out[f"{name}_accuracy"] = float(right[mask].mean()) if mask.any() else float("nan")
    return out


def held_out_sets(number: int, root: str | None = None) -> dict[str, str]:
    """The held-out sets of submodel ``number`` that exist: the committed balanced,
    uniform, rejection-sampled and joint-limit sets (the last two, where not committed,
    from ``data/test/smNN-rejection`` and ``data/test/smNN-limits`` when made)."""
    from importlib import resources

    shipped = str(resources.files("sca_gym.models") / "icub_v2_5" / "testsets")
    sets = {kind: os.path.join(shipped, f"sm{number:02d}-{kind}.npz")
            for kind in ("balanced", "uniform", "rejection", "limits")}
    for kind in ("rejection", "limits"):
        made = os.path.join(root or "data/test", f"sm{number:02d}-{kind}")
        if not os.path.exists(sets[kind]) and os.path.exists(
                os.path.join(made, "manifest.json")):
            sets[kind] = made
    return {k: v for k, v in sets.items() if os.path.exists(v)}


def relabelled(test: str, number: int, geometry: str, cache: str,
               threshold: float = 0.01) -> np.ndarray:
    """Distances (N,) of the postures of held-out set ``test`` in ``geometry``, exact
    enough for its labels at ``threshold`` and 5 cm (cached as an npz in ``cache``)."""
    from ..dataset import load_dataset
    from ..dataset.sampler import submodel_postures
    from ..io import read_npz
    from ..mesh_checker import MeshChecker
    from ..robot import ICub
    from ..submodels import submodel

    name = f"labels-{geometry}-{threshold:g}-{os.path.basename(test)}".removesuffix(".npz")
    path = os.path.join(cache, name + ".npz")
    if os.path.exists(path):
        return read_npz(path)["distance"]
    data = load_dataset(test)
    robot = ICub(data.config.robot)
    checker = MeshChecker(robot, geometry=geometry)
    q = submodel_postures(robot, submodel(number), data.features)
    d = np.array([checker.query(row, [number], levels=(threshold, NEAR))[0][0] for row in q])
    os.makedirs(cache, exist_ok=True)
    write_npz(path, distance=d.astype(np.float32))
    return d


def geometry_agreement(number: int, geometry: str, threshold: float, cache: str,
                       truth_threshold: float = 0.01) -> dict:
    """How a ground-truth geometry's labels (collided below ``threshold`` in
    ``geometry``) depart from the truth of record (the exact meshes, collided below
    ``truth_threshold``) on the held-out postures of submodel ``number``: per set, the
    share of the meshes' collided postures it calls free (``collided_called_free``, the
    danger) and of their free ones it calls collided (``free_called_collided``)."""
    from ..dataset import load_dataset

    out = {}
    for kind, test in held_out_sets(number).items():
        distance = load_dataset(test).distance  # exact meshes, exact below 5 cm
        exact = distance < truth_threshold
        if geometry != "exact":
            distance = relabelled(test, number, geometry, cache, threshold)
        out[kind] = _departure(exact, distance < threshold)
    return out


def _departure(exact: np.ndarray, called: np.ndarray) -> dict:
    """Where collided calls ``called`` depart from the meshes' collided ``exact``."""
    return {"postures": int(len(exact)), "collided": int(exact.sum()),
            "collided_called_free": float(np.mean(~called[exact])) if exact.any() else None,
            "free_called_collided": float(np.mean(called[~exact])) if (~exact).any()
            else None}


def _agreement(number: int, called, truth_threshold: float) -> dict:
    from ..dataset import load_dataset

    out = {}
    for kind, test in held_out_sets(number).items():
        data = load_dataset(test)
        out[kind] = _departure(data.distance < truth_threshold, called(data))
    return out


def model_agreement(model, truth_threshold: float = 0.01) -> dict:
    """How a model's calls (collided where Gamma <= 0) depart from the exact meshes'
    labels (collided below ``truth_threshold``) on its submodel's held-out postures,
    whatever ground truth it learned: the question for a model of another geometry,
    which :func:`~sca_gym.learning.evaluate.evaluate_model` refuses to score."""
    return _agreement(model.submodel, lambda data: model.gamma(data.features) <= 0,
                      truth_threshold)


def boundary_agreement(boundary, number: int, truth_threshold: float = 0.01) -> dict:
    """:func:`model_agreement` for submodel ``number`` of a loaded model set (a
    :class:`~sca_gym.boundary.Boundary`), mirrored submodels included: their calls
    come through the partner's network, as the set serves them."""
    from ..dataset.sampler import submodel_postures
    from ..submodels import submodel

    sm = submodel(number)

    def called(data) -> np.ndarray:
        q = submodel_postures(boundary.robot, sm, data.features)
        return boundary.gamma_of(q, [number])[:, 0] <= 0

    return _agreement(number, called, truth_threshold)


def run_variant(variant: Variant, out: str, progress: bool = False) -> dict:
    """Train ``variant`` and evaluate it on :func:`held_out_sets`; writes and returns its
    result (an existing result file is returned as it is: the study resumes)."""
    from ..dataset import load_dataset

    path = os.path.join(out, f"sm{variant.submodel:02d}-{variant.name}.json")
    if os.path.exists(path):
        with open(path) as fh:
            return json.load(fh)
    data = load_dataset(variant.data)
    if data.config.submodel != variant.submodel:
        raise ValueError(f"{variant.data} holds submodel {data.config.submodel}, not "
                         f"{variant.submodel}")
    if data.config.geometry != variant.geometry:
        raise ValueError(f"{variant.data} is labelled in geometry {data.config.geometry!r}, "
                         f"the variant asks for {variant.geometry!r}")
    n = len(data) if variant.records is None else variant.records
    if n > len(data):
        raise ValueError(f"{variant.data} holds {len(data)} records, fewer than {n}")
    if variant.threshold > data.config.near:
        raise ValueError(f"threshold {variant.threshold} m is beyond the dataset's exact "
                         f"distances (< {data.config.near} m)")
    x, d = data.features[:n], data.distance[:n]
    config = TrainConfig(seed=variant.seed, hidden=tuple(variant.hidden),
                         max_minutes=variant.max_minutes, max_epochs=variant.max_epochs)
    t0 = time.perf_counter()
    network, info = train_network(x, d < variant.threshold, config, progress=progress)
    result = {"variant": asdict(variant), "records": int(n),
              "train_collided_share": float(np.mean(d < variant.threshold)),
              "epochs": info["epochs"], "val_accuracy": info["val_accuracy"],
              "seconds": time.perf_counter() - t0,
              "train": bucket_metrics(network.gamma(x), d, variant.threshold)}
    result["tests"], vs_exact = _score(network, variant, out)
    if vs_exact:
        result["tests_vs_exact"] = vs_exact
    os.makedirs(out, exist_ok=True)
    write_npz(path.removesuffix(".json") + ".npz", **network.arrays())
    write_json(result, path)
    return result


def _score(network, variant: Variant, out: str) -> tuple[dict, dict]:
    from ..dataset import load_dataset

    tests, vs_exact = {}, {}
    for kind, test in held_out_sets(variant.submodel).items():
        t = load_dataset(test)
        gamma = network.gamma(t.features)
        if variant.geometry == "exact":
            tests[kind] = bucket_metrics(gamma, t.distance, variant.threshold)
            continue
        d = relabelled(test, variant.submodel, variant.geometry, out, variant.threshold)
        tests[kind] = bucket_metrics(gamma, d, variant.threshold)
        vs_exact[kind] = bucket_metrics(gamma, t.distance, variant.threshold)
    return tests, vs_exact


def rescore(out: str, submodel: int | None = None, name: str | None = None) -> list[str]:
    """Judge every saved variant network in ``out`` (or those of ``submodel`` and
    ``name``) on the held-out sets that exist now (e.g. rejection-sampled sets made
    after it trained); returns the results updated."""
    from ..io import read_npz
    from .network import Network

    updated = []
    pattern = (f"sm{submodel:02d}" if submodel else "sm*") + f"-{name or '*'}.json"
    for path in sorted(glob.glob(os.path.join(out, pattern))):
        weights = path.removesuffix(".json") + ".npz"
        if not os.path.exists(weights):
            continue
        with open(path) as fh:
            result = json.load(fh)
        v = result["variant"]
        variant = Variant(**{**v, "hidden": tuple(v["hidden"])})
        tests, vs_exact = _score(Network.from_arrays(read_npz(weights)), variant, out)
        result["tests"] = tests
        if vs_exact:
            result["tests_vs_exact"] = vs_exact
        write_json(result, path)
        updated.append(path)
    return updated


def study_table(folder: str) -> str:
    """A markdown table of every variant result in ``folder``."""
    rows = []
    for path in sorted(glob.glob(os.path.join(folder, "sm*.json"))):
        with open(path) as fh:
            r = json.load(fh)
        v = r["variant"]
        cells = [str(v["submodel"]), v["name"], v.get("geometry", "exact"),
                 f"{r['records'] // 1000}k",
                 f"{100 * v['threshold']:g} cm", "-".join(map(str, v["hidden"])),
                 f"{r['train']['accuracy']:.4f}"]
        for kind in _TABLE_SETS:
            m = r["tests"].get(kind)
            cells += ([f"{m['accuracy']:.4f}", f"{m['TPR']:.3f}", f"{m['TNR']:.3f}",
                       f"{m['collided_accuracy']:.3f} / {m['near_accuracy']:.3f} / "
                       f"{m['free_accuracy']:.3f}"] if m else ["-"] * 4)
        rows.append("| " + " | ".join(cells) + " |")
    head = ("| SM | variant | geometry | records | collided below | network | train acc | "
            + " | ".join(f"{k} acc | TPR | TNR | by bucket (c / n / f)"
                         for k in _TABLE_SETS) + " |")
    return "\n".join([head, "|" + "---|" * (7 + 4 * len(_TABLE_SETS))] + rows)


_TABLE_SETS = ("balanced", "rejection", "uniform", "limits")
