"""Checkpoints of a training run, so that an interrupted run resumes where it stopped.

A network on millions of records trains for an hour or more on one core, longer than a
job may live. Every few minutes the run saves its whole state: the network, Adam's
moments, the learning-rate schedule, the generator that shuffles the mini-batches, the
best validation epoch so far and its weights, the history and the seconds spent. Run
again on the same data with the same options, it goes on from the last saved epoch and
ends with the weights an uninterrupted run gives on the same device and thread count.

A checkpoint records the identity of its run: the training options that shape the
trajectory (all of :class:`~sca_gym.learning.TrainConfig` but those that only say when
to stop: ``max_minutes``, ``patience``, and ``max_epochs`` unless the schedule is cosine)
and a digest of the features and labels. So a run can also be resumed with more epochs
or minutes than it was started with. A checkpoint of another run is refused with a
message, never silently replaced.
"""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

CHECKPOINT_MINUTES = 2.0  #: default interval between saves, minutes
# options that do not change the trajectory (max_epochs sets the cosine schedule's length)
_WHEN_TO_STOP = ("max_minutes", "patience", "max_epochs")


def checkpoint_path(folder: str, submodel: int) -> str:
    """Where a training into ``folder`` keeps submodel ``submodel``'s checkpoint."""
    return os.path.join(folder, f"sm{submodel:02d}.checkpoint.pt")


def restart_checkpoints(checkpoint: str | None, restarts: int) -> list[str | None]:
    """The checkpoint file of each initialisation of a training with ``restarts``:
    ``checkpoint`` itself for the first (so a run without restarts keeps its name),
    ``smNN.rK.checkpoint.pt`` for the K-th after it."""
    if checkpoint is None:
        return [None] * restarts
    stem = checkpoint.removesuffix(".checkpoint.pt")
    return [checkpoint, *(f"{stem}.r{r}.checkpoint.pt" for r in range(1, restarts))]


def remove_checkpoints(paths: list[str | None]) -> None:
    """Remove those of ``paths`` that exist (a saved model's runs: none is to resume)."""
    for path in paths:
        if path is not None and os.path.exists(path):
            os.remove(path)


def run_identity(config: dict, features: np.ndarray, labels: np.ndarray) -> dict:
    """What a checkpoint must match to be resumed: the options (less those that only
    say when to stop) and a digest of features (N, dim) and labels (N,)."""
    digest = hashlib.blake2b(digest_size=16)
    digest.update(np.ascontiguousarray(features).view(np.uint8).reshape(-1))
    digest.update(np.ascontiguousarray(labels, dtype=bool).view(np.uint8))
    options = {k: v for k, v in config.items()
               if k not in _WHEN_TO_STOP or (k == "max_epochs" and config["schedule"] == "cosine")}
    # through JSON, so that tuples and lists compare equal after a reload
    return json.loads(json.dumps({"options": options, "records": int(len(labels)),
                                  "inputs": int(features.shape[1]),
                                  "data": digest.hexdigest()}))


def save_checkpoint(path: str, identity: dict, state: dict) -> None:
    """Write ``state`` (tensors, numbers, lists, dicts) with ``identity`` atomically and
    flushed to disk: a crash leaves the previous checkpoint or the whole new one."""
    import torch

    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "wb") as fh:
        torch.save({"identity": json.dumps(identity, sort_keys=True), "state": state}, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def load_checkpoint(path: str, identity: dict) -> dict | None:
    """The saved state at ``path``, None when there is none; ValueError when the file
    cannot be read or belongs to another run."""
    import torch

    if not os.path.exists(path):
        return None
    remedy = "remove it (or pass --fresh) to train from the first epoch"
    try:
        saved = torch.load(path, weights_only=True, map_location="cpu")
        theirs = json.loads(saved["identity"])
        state = saved["state"]
    except Exception as exc:  # a damaged file can fail anywhere in the unpickler
        raise ValueError(f"the training checkpoint {path} cannot be read ({exc}); "
                         f"{remedy}") from exc
    if theirs != identity:
        differ = sorted(k for k in set(theirs) | set(identity)
                        if theirs.get(k) != identity.get(k))
        if "options" in differ:
            a, b = theirs.get("options", {}), identity["options"]
            differ += [f"option {k}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
            differ.remove("options")
        raise ValueError(f"{path} is the checkpoint of another training (its "
                         f"{', '.join(differ)} differ from this run's); {remedy}, or train "
                         f"into another folder")
    return state
