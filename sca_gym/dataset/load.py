"""Reading datasets: a folder or packed file, verified, or several parts of one
submodel as one."""

from __future__ import annotations

import os

import numpy as np

from ..submodels import submodel
from .config import DatasetConfig
from .store import Dataset, chunk_keys, chunk_path, read_chunk, read_manifest


def load_records(folder: str, config: DatasetConfig, manifest: dict | None = None) -> dict:
    """Every chunk of a dataset folder (``manifest``: its manifest, for the chunks a
    grown dataset kept), verified and concatenated."""
    dim = submodel(config.submodel).dim
    parts, missing = [], []
    for i in range(config.n_chunks):
        if not os.path.exists(chunk_path(folder, i)):
            missing.append(i)
            continue
        parts.append(read_chunk(folder, config, i, dim, chunk_keys(config, manifest, i)))
    if missing:
        raise ValueError(f"{folder}: dataset incomplete, {len(missing)} of {config.n_chunks} "
                         f"chunks missing (first: {missing[0]}); rerun the same "
                         f"`sca-gym dataset` command to finish it")
    return {k: np.concatenate([p[k] for p in parts]) for k in
            ("features", "label", "distance", "pair", "bucket", "source")}


def load_dataset(path: str) -> Dataset:
    """A complete dataset: a folder written by :func:`generate_dataset` or a file
    written by :func:`pack_dataset`. Corrupt or missing parts raise ValueError."""
    if not os.path.exists(path):
        raise ValueError(f"no dataset at {path}: neither a dataset folder nor a packed file")
    if os.path.isfile(path):
        from .pack import load_packed

        return load_packed(path)
    manifest = read_manifest(path)
    if manifest is None:
        raise ValueError(f"{path} holds no dataset (no manifest.json); generate one with "
                         f"`sca-gym dataset`")
    config = DatasetConfig.from_dict(manifest["config"])
    data = load_records(path, config, manifest)
    if manifest.get("status") != "complete":
        raise ValueError(f"{path}: dataset generation did not finish; rerun the same "
                         f"`sca-gym dataset` command")
    return Dataset(manifest=manifest, **data)


def load_datasets(paths: list[str]) -> Dataset:
    """Complete datasets of one submodel, concatenated in the given order: uniform
    training data and data drawn where a task goes (``--around``), for instance.

    The parts must share the submodel, robot model and hash, geometry and thresholds,
    so that labels and distances mean the same in each. The result's manifest is the
    first part's, with ``parts`` listing every part (path, configuration, records,
    content hash)."""
    if isinstance(paths, str):
        paths = [paths]
    if not paths:
        raise ValueError("no dataset given")
    parts = [load_dataset(p) for p in paths]
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    same = ("submodel", "robot", "geometry", "margin", "near_band")
    for path, part in zip(paths[1:], parts[1:], strict=True):
        diff = [f"{k}: {getattr(part.config, k)!r} != {getattr(first.config, k)!r}"
                for k in same if getattr(part.config, k) != getattr(first.config, k)]
        if part.manifest["robot"]["hash"] != first.manifest["robot"]["hash"]:
            diff.append("robot hash (other URDF/mesh files)")
        if part.manifest["pairs"] != first.manifest["pairs"]:
            diff.append("checked link pairs")
        if diff:
            raise ValueError(f"{path} cannot train with {paths[0]}: " + "; ".join(diff))
    manifest = dict(first.manifest)
    manifest["parts"] = [{"path": p, "config": d.manifest["config"],
                          "config_key": d.manifest["config_key"], "records": len(d),
                          "content_hash": d.content_hash}
                         for p, d in zip(paths, parts, strict=True)]
    manifest["counts"] = {k: int(sum(d.manifest["counts"][k] for d in parts))
                          for k in first.manifest["counts"]}
    return Dataset(manifest=manifest, **{k: np.concatenate([getattr(d, k) for d in parts])
                                         for k in ("features", "label", "distance", "pair",
                                                   "bucket", "source")})
