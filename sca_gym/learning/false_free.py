"""Calibrating Gamma's zero to a false-free rate on uniform collided postures.

A network's uniform false-free rate (:func:`sca_gym.learning.metrics.confusion` on
uniformly drawn collided postures: the share called free, Gamma > 0) is what a planner
or a safety filter lets through. Moving the zero to an offset b >= 0,

    Gamma'(q) = Gamma(q) - b,

lowers it: FF(b) = P(Gamma > b | collided, uniform) falls with b, and some free
postures near the boundary are called collided instead. A network's offset is the
smallest b >= 0 at which FF(b) <= r on a *calibration* set of uniform collided postures
drawn apart from the held-out sets (another seed), on each submodel the network serves
(its own, and its mirror partner's through the mirror map: the larger offset of the
two). As with a TNR target (:mod:`.calibration`) it is folded into the free output's
bias, so every kernel carries it unchanged; the card keeps the bias it replaced, so a
calibration to another rate, or on other data, starts from the trained network again.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from ..submodels import SUBMODELS, submodel
from .calibration import shift_zero, tnr_offset
from .model import BoundaryModel, load_model
from .network import FREE_OUTPUT, Network
from .points_network import PointsNetwork

#: the card's entry of a false-free calibration
RECORD = "false_free_calibration"


def false_free_offset(gamma_collided: np.ndarray, rate: float) -> float:
    """The smallest b >= 0 with mean(gamma_collided > b) <= ``rate`` (0 if already)."""
    if not 0 <= rate < 1:
        raise ValueError(f"a false-free rate is in [0, 1), not {rate}")
    return tnr_offset(gamma_collided, 1.0 - rate)


def served(number: int, mirrored: list[int]) -> list[int]:
    """The submodels network ``number`` serves in a set whose ``mirrored`` submodels go
    through their partners' networks: its own, and the mirrored ones it is partner of."""
    return [number, *(m for m in mirrored if submodel(m).mirror_of == number)]


def partner_gamma(model: BoundaryModel, number: int, features: np.ndarray) -> np.ndarray:
    """Gamma of ``model`` (the network of its own submodel) for submodel ``number``'s
    features (N, dim) in [0, 1]: through the mirror map when ``number`` is a mirror, as
    :class:`~sca_gym.Boundary` evaluates it."""
    x = np.asarray(features, dtype=np.float64)
    if number != model.submodel:
        if submodel(number).mirror_of != model.submodel:
            raise ValueError(f"the network of submodel {model.submodel} does not serve "
                             f"submodel {number}")
        perm, flip = submodel(number).mirror_map
        x = np.where(flip, 1.0 - x[:, perm], x[:, perm])
    return model.gamma(x)


def _mlp(model: BoundaryModel) -> Network:
    net = model.network
    return net.network if isinstance(net, PointsNetwork) else net


def restore(model: BoundaryModel) -> None:
    """Put back the trained zero of a calibrated ``model`` (in place; none: no-op)."""
    record = model.card.pop(RECORD, None)
    if record is not None:
        _mlp(model).biases[-1][FREE_OUTPUT] = record["free_bias_before"]


def calibrate(model: BoundaryModel, rate: float, sets: dict[int, tuple[str, object]]
              ) -> dict:
    """Move ``model``'s zero (in place, from its trained one) so that at most ``rate``
    of the collided records of each calibration dataset in ``sets`` ({submodel it
    serves: (its path, the loaded dataset)}) are called free. Returns the card's
    record: the rate, the offset b, the bias it replaced and, per dataset, its hash and
    the rates before and after."""
    restore(model)
    xs, gammas = {}, {}  # per set: its collided records' features, their trained Gamma
    for number, (path, data) in sets.items():
        if data.config.submodel != number:
            raise ValueError(f"{path} holds submodel {data.config.submodel}, not {number}")
        if data.manifest["robot"]["hash"] != model.card["robot"]["hash"]:
            raise ValueError(f"{path} was generated from other URDF/mesh files than the "
                             f"model was trained on; draw the calibration set again")
        if data.config.geometry != model.geometry:
            raise ValueError(f"a calibration set of submodel {number} is in the "
                             f"{data.config.geometry!r} geometry, the model learned "
                             f"{model.geometry!r}")
        if data.config.margin < model.margin:  # (collided below its own margin only)
            raise ValueError(f"{path} holds postures collided below "
                             f"{data.config.margin} m; it cannot calibrate a network of the "
                             f"{model.margin} m threshold: draw one at that margin")
        collided = data.collided(model.margin)
        if not collided.any():
            raise ValueError(f"the calibration set of submodel {number} holds no posture "
                             f"collided at {model.margin} m")
        xs[number] = data.features[collided]
        gammas[number] = partner_gamma(model, number, xs[number])
    b = max(false_free_offset(g, rate) for g in gammas.values())
    before = float(_mlp(model).biases[-1][FREE_OUTPUT])
    shift_zero(_mlp(model), b)
    record = {"false_free": rate, "offset": b, "free_bias_before": before, "sets": {
        str(number): {"dataset": path, "content_hash": data.content_hash,
                      "collided": int(len(xs[number])),
                      "false_free_before": float(np.mean(gammas[number] > 0)),
                      "false_free_after": float(np.mean(
                          partner_gamma(model, number, xs[number]) > 0))}
        for number, (path, data) in sets.items()}}
    model.card[RECORD] = record
    return record


def rescore_card(model: BoundaryModel) -> None:
    """Evaluate again each held-out metric ``model``'s card records (its dataset, at its
    margin), after a change of the zero."""
    from .evaluate import evaluate_model

    for kind, old in model.card.get("metrics", {}).items():
        if not os.path.exists(old["dataset"]):
            raise ValueError(f"the card's {kind!r} metrics were measured on "
                             f"{old['dataset']}, which is not here; run from the folder "
                             f"the card's paths are relative to (the repository root)")
        model.card["metrics"][kind] = evaluate_model(model, old["dataset"], old["margin_m"])


def is_calibrated(card: dict, rate: float, hashes: dict[int, str]) -> bool:
    """Whether ``card`` records a calibration to ``rate`` on datasets of these content
    ``hashes`` ({submodel: hash})."""
    record = card.get(RECORD)
    return (record is not None and record["false_free"] == rate
            and {int(k): v["content_hash"] for k, v in record["sets"].items()} == hashes)


def calibrate_folder(folder: str, rates: dict[int, float], sets: dict[int, str],
                     mirrored: list[int], robot=None,
                     rescore: Callable[[BoundaryModel], None] | None = rescore_card,
                     command: str | None = None,
                     log: Callable[[str], None] = print) -> dict[int, dict]:
    """Calibrate the networks of the model set in ``folder`` (in place): network k to
    false-free rate ``rates[k]`` on the datasets ``sets`` ({submodel: path}) of the
    submodels it serves (:func:`served`, with the set's ``mirrored`` ones). A network
    whose card records the same rate on the same data is left as it is.
    ``rescore(model)``: refresh the card's held-out metrics after the change (default
    :func:`rescore_card`). Returns {k: record}."""
    from ..dataset import load_dataset

    loaded = {m: (path, load_dataset(path)) for m, path in sets.items()}
    out = {}
    for k, rate in sorted(rates.items()):
        if k not in {sm.number for sm in SUBMODELS}:
            raise ValueError(f"no submodel {k}")
        model = load_model(folder, k, robot)
        own = {m: loaded[m] for m in served(k, mirrored) if m in loaded}
        missing = sorted(set(served(k, mirrored)) - set(own))
        if missing:
            raise ValueError(f"no calibration set for submodel(s) {missing}, which the "
                             f"network of {k} serves")
        if is_calibrated(model.card, rate, {m: d.content_hash for m, (_, d) in own.items()}):
            out[k] = model.card[RECORD]
            continue
        record = calibrate(model, rate, own)
        if command is not None:
            record["command"] = command
        if rescore is not None:
            rescore(model)
        model.save(folder)
        log(f"submodel {k}: offset {record['offset']:.3f}, false-free "
            + ", ".join(f"{m} {s['false_free_before']:.4f} -> {s['false_free_after']:.4f}"
                        for m, s in record["sets"].items()))
        out[k] = record
    return out
