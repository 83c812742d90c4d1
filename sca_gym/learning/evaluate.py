"""Evaluating a boundary model on a held-out dataset, in the paper's metrics."""

from __future__ import annotations

import time

import numpy as np

from .metrics import confusion
from .model import BoundaryModel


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
    margin = model.margin if margin is None else margin
    metrics = confusion(data.collided(margin), model.gamma(data.features))
    times = []
    for x in data.features[:200]:
        t = time.perf_counter()
        model.gamma(x[None])
        times.append(time.perf_counter() - t)
    metrics.update({"dataset": data_path, "content_hash": data.content_hash,
                    "margin_m": margin, "uniform": data.config.uniform,
                    "eval_us_per_posture": float(np.median(times) * 1e6)})
    return metrics
