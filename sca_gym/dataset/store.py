"""Dataset folders on disk: a manifest and chunk files, each written atomically.

Layout of a dataset folder::

    manifest.json          configuration, robot model and hash, code version, pairs,
                           status ("incomplete" / "complete"), counts per class
    chunks/chunk-000000.npz ...   one file per chunk

A chunk is written to a temporary file and renamed, so a killed run leaves either a
whole chunk or none. On reading, every chunk is checked (zip CRCs, keys, shapes, dtypes,
configuration key, index); a chunk that fails is a :class:`CorruptChunk`, never data.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass

import numpy as np

from ..io import read_json, read_npz, write_json, write_npz
from .config import DatasetConfig

MANIFEST = "manifest.json"
FORMAT = "sca-gym-dataset/1"
ARRAYS = {  # name: (dtype, per-row shape is (dim,) for features, () otherwise)
    "features": np.float32, "label": np.int8, "distance": np.float32,
    "pair": np.int16, "bucket": np.int8, "source": np.int8,
}


class CorruptChunk(ValueError):
    """A chunk file that is truncated, corrupt or from another dataset."""


def chunk_path(folder: str, index: int) -> str:
    return os.path.join(folder, "chunks", f"chunk-{index:06d}.npz")


def write_chunk(folder: str, config: DatasetConfig, index: int, records: dict) -> None:
    """Write chunk ``index`` atomically (temporary file in the same folder, rename)."""
    path = chunk_path(folder, index)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    meta = {"config_key": config.key, "index": index, "stats": records["stats"]}
    write_npz(path, compressed=True, sync=True, meta=np.array(json.dumps(meta)),
              **{k: records[k] for k in ARRAYS})


def chunk_keys(config: DatasetConfig, manifest: dict | None, index: int) -> set[str]:
    """Configuration keys a valid chunk ``index`` may carry: the dataset's own, and, for
    the chunks a grown dataset kept, the key of each smaller dataset it grew from."""
    keys = {config.key}
    for g in (manifest or {}).get("grown_from", []):
        if index < g["chunks"]:
            keys.add(g["config_key"])
    return keys


def read_chunk(folder: str, config: DatasetConfig, index: int, dim: int,
               keys: set[str] | None = None) -> dict:
    """Read and verify chunk ``index`` (its configuration key must be in ``keys``,
    default: the configuration's own); :class:`CorruptChunk` says what is wrong."""
    path = chunk_path(folder, index)
    try:
        data = read_npz(path)
    except ValueError as exc:
        raise CorruptChunk(f"{path}: {exc}") from exc
    missing = (set(ARRAYS) | {"meta"}) - set(data)
    if missing:
        raise CorruptChunk(f"{path}: missing arrays {sorted(missing)}")
    meta = json.loads(str(data.pop("meta")))
    if meta.get("config_key") not in (keys or {config.key}) or meta.get("index") != index:
        raise CorruptChunk(f"{path}: belongs to another dataset or chunk "
                           f"(key {meta.get('config_key')}, index {meta.get('index')})")
    n = len(data["label"])
    if n != meta["stats"]["records"]:
        raise CorruptChunk(f"{path}: {n} records, its header says {meta['stats']['records']}")
    for k, dtype in ARRAYS.items():
        shape = (n, dim) if k == "features" else (n,)
        if data[k].dtype != dtype or data[k].shape != shape:
            raise CorruptChunk(f"{path}: array {k} is {data[k].dtype}{data[k].shape}, "
                               f"expected {np.dtype(dtype)}{shape}")
    if n and (not np.isfinite(data["features"]).all() or data["features"].min() < 0
              or data["features"].max() > 1):
        raise CorruptChunk(f"{path}: features outside [0, 1]")
    data["stats"] = meta["stats"]
    return data


def read_manifest(folder: str) -> dict | None:
    """The manifest of a dataset folder, None when there is none."""
    path = os.path.join(folder, MANIFEST)
    manifest = read_json(path, "it is not a readable dataset manifest: move it away or "
                               "choose another folder")
    if manifest is None:
        return None
    if manifest.get("format") != FORMAT:
        raise ValueError(f"{path} is not an sca-gym dataset manifest (format "
                         f"{manifest.get('format')!r}, expected {FORMAT!r})")
    return manifest


def write_manifest(folder: str, manifest: dict) -> None:
    write_json(manifest, os.path.join(folder, MANIFEST))


@dataclass
class Dataset:
    """Records of one submodel's dataset, in chunk order.

    Attributes:
        features: (N, dim) float32 normalised joint positions in [0, 1], feature order
            of the submodel.
        label: (N,) int8, 0 collided, 1 near, 2 free (by ``distance``).
        distance: (N,) float32 minimum distance (m), exact below the near threshold.
        pair: (N,) int16 index into ``manifest["pairs"]`` of the closest link pair.
        bucket: (N,) int8 quota bucket the record filled (0, 1, 2).
        source: (N,) int8, 0 uniform proposal, 1 balancing perturbation.
        manifest: the dataset manifest.
    """

    features: np.ndarray
    label: np.ndarray
    distance: np.ndarray
    pair: np.ndarray
    bucket: np.ndarray
    source: np.ndarray
    manifest: dict

    def __len__(self) -> int:
        return len(self.label)

    @property
    def config(self) -> DatasetConfig:
        return DatasetConfig.from_dict(self.manifest["config"])

    @property
    def content_hash(self) -> str:
        """SHA-256 over the records (features, labels, distances): identifies the data."""
        h = hashlib.sha256()
        for a in (self.features, self.label, self.distance):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()

    def collided(self, margin: float | None = None) -> np.ndarray:
        """Boolean (N,): distance below ``margin`` (default: the dataset's margin).
        Relabelling with a larger margin is exact up to the near threshold."""
        m = self.config.margin if margin is None else margin
        if m > self.config.near:
            raise ValueError(f"margin {m} m exceeds this dataset's exact range "
                             f"(< {self.config.near} m)")
        return self.distance < m
