"""Evaluating a boundary model on a held-out dataset, in the paper's metrics."""

from __future__ import annotations

import time

import numpy as np

from .metrics import confusion
from .model import BoundaryModel
from .train import sampling_record


def check_geometry_match(model_geometry: str, truth_geometry: str, what: str) -> None:
    """Refuse to judge a model by a ground truth of another collision geometry: its
    Gamma describes other link shapes (:data:`sca_gym.geometry.GEOMETRIES`)."""
    if model_geometry != truth_geometry:
        raise ValueError(f"the model was trained in the {model_geometry!r} collision "
                         f"geometry, {what} is in {truth_geometry!r}; use a model and a "
                         f"ground truth of the same geometry")


def median_eval_seconds(gamma, x: np.ndarray, n: int = 200) -> float:
    """Median seconds of ``gamma`` on one posture (rows of ``x``, one at a time)."""
    times = []
    for row in x[:n]:
        t = time.perf_counter()
        gamma(row[None])
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def bucket_masks(distance: np.ndarray, margin: float, near: float) -> dict[str, np.ndarray]:
    """The distance buckets: ``collided`` (d < margin), ``near`` (margin <= d < near) and
    ``free`` (d >= near)."""
    return {"collided": distance < margin, "near": (distance >= margin) & (distance < near),
            "free": distance >= near}


def by_bucket(gamma: np.ndarray, distance: np.ndarray, margin: float, near: float) -> dict:
    """Share called right per :func:`bucket_masks` bucket (collided: Gamma <= 0; near and
    free: Gamma > 0); None for an empty bucket."""
    called_free = gamma > 0
    return {k: (float(np.mean(called_free[m] != (k == "collided"))) if m.any() else None)
            for k, m in bucket_masks(distance, margin, near).items()}


def evaluate_model(model: BoundaryModel, data_path: str, margin: float | None = None) -> dict:
    """Metrics (:func:`sca_gym.learning.metrics.confusion`) of ``model`` on a dataset,
    with the dataset's hash and the median evaluation time per posture (numpy, one
    posture at a time, microseconds).

    The truth is ``distance < margin`` (default: the model's own margin)."""
    from ..dataset import load_dataset

    data = load_dataset(data_path)
    if data.config.submodel != model.submodel:
        raise ValueError(f"{data_path} holds submodel {data.config.submodel}, the model is "
                         f"for submodel {model.submodel}")
    if data.manifest["robot"]["hash"] != model.card["robot"]["hash"]:
        raise ValueError(f"{data_path} was generated from other URDF/mesh files than the "
                         f"model was trained on")
    check_geometry_match(model.geometry, data.config.geometry, data_path)
    margin = model.margin if margin is None else margin
    gamma = model.gamma(data.features)
    metrics = confusion(data.collided(margin), gamma)
    metrics["by_bucket"] = by_bucket(gamma, data.distance, margin,
                                     float(model.card["thresholds_m"]["near"]))
    metrics.update({"dataset": data_path, "content_hash": data.content_hash,
                    "margin_m": margin, "uniform": data.config.uniform,
                    "geometry": data.config.geometry, **sampling_record(data.config),
                    "eval_us_per_posture": 1e6 * median_eval_seconds(model.gamma,
                                                                       data.features)})
    return metrics


def _boundary_gamma(boundary, number: int, data_path: str, margin: float | None):
    """Gamma of submodel ``number`` over its dataset's records as full postures, the
    truth (collided below ``margin``, default the boundary's) and the dataset."""
    from ..dataset import load_dataset
    from ..dataset.sampler import submodel_postures
    from ..submodels import submodel

    data = load_dataset(data_path)
    if data.config.submodel != number:
        raise ValueError(f"{data_path} holds submodel {data.config.submodel}, not {number}")
    check_geometry_match(boundary.geometry, data.config.geometry, data_path)
    q = submodel_postures(boundary.robot, submodel(number), data.features)
    margin = boundary.margin if margin is None else margin
    return boundary.gamma(q)[:, number - 1], data.collided(margin), data, margin


def gamma_margin_rates(boundary, number: int, data_path: str, gamma_margins,
                       margin: float | None = None) -> dict:
    """For each threshold m on Gamma (a validity margin, as the planners use): the share
    of the collided records with Gamma > m (``false_free``: passed as valid) and of the
    free ones with Gamma <= m (``rejected_free``); None for a class the set does not
    hold (the ``collided`` held-out sets hold collided postures only)."""
    gamma, collided, data, margin = _boundary_gamma(boundary, number, data_path, margin)

    def share(values, m, above):
        return None if not len(values) else float(np.mean(values > m if above else values <= m))

    return {"dataset": data_path, "content_hash": data.content_hash, "margin_m": margin,
            "collided": int(collided.sum()), "free": int((~collided).sum()),
            "rates": [{"gamma_margin": float(m),
                       "false_free": share(gamma[collided], m, True),
                       "rejected_free": share(gamma[~collided], m, False)}
                      for m in gamma_margins]}


def evaluate_boundary(boundary, number: int, data_path: str,
                      margin: float | None = None) -> dict:
    """Metrics of the whole-body :class:`~sca_gym.Boundary` for submodel ``number`` on
    that submodel's dataset: the records become full postures (other joints at the
    zero posture the data was drawn at) and go through the fused evaluator, so a
    mirrored submodel is scored through its partner's network."""
    gamma, collided, data, margin = _boundary_gamma(boundary, number, data_path, margin)
    metrics = confusion(collided, gamma)
    metrics["by_bucket"] = by_bucket(gamma, data.distance, margin, data.config.near)
    metrics.update({"dataset": data_path, "content_hash": data.content_hash,
                    "margin_m": margin, "network_of": boundary.sources[number]})
    return metrics
