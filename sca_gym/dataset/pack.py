"""One-file, compact copies of datasets, for the held-out test sets in ``models/``.

A packed file is a compressed npz holding the manifest (JSON) and:

* ``features``: grid codes (uint8 / uint16) when the dataset was drawn with
  ``quantize`` bits, the value being ``(code + 0.5) / 2**bits`` exactly as labelled;
  float32 otherwise;
* ``distance_um``: uint16, the distance in whole micrometres rounded down and capped at
  65535 (so ``d < m`` is preserved for any threshold ``m`` of whole micrometres below
  65.5 mm);
* ``label``, ``pair``, ``bucket``, ``source``: as in the dataset.
"""

from __future__ import annotations

import json
import os

import numpy as np

from ..io import read_npz, write_json, write_npz
from ..submodels import submodel
from .config import DatasetConfig
from .store import Dataset

_UM_CAP = 65535


def pack_dataset(dataset: Dataset, path: str) -> int:
    """Write ``dataset`` to ``path`` (npz) atomically, and its manifest (with the
    records' content hash) beside it as ``<path without .npz>.json``; returns the npz
    size in bytes."""
    bits = dataset.config.quantize
    if bits is None:
        features = dataset.features
    else:
        codes = np.floor(dataset.features.astype(np.float64) * 2**bits)
        features = codes.astype(np.uint8 if bits <= 8 else np.uint16)
    um = np.minimum(np.floor(dataset.distance.astype(np.float64) * 1e6), _UM_CAP)
    write_npz(path, compressed=True, manifest=np.array(json.dumps(dataset.manifest)),
              features=features, distance_um=um.astype(np.uint16), label=dataset.label,
              pair=dataset.pair, bucket=dataset.bucket, source=dataset.source)
    write_json({**dataset.manifest, "content_hash": dataset.content_hash,
                "packed_file": os.path.basename(path)}, path.removesuffix(".npz") + ".json")
    return os.path.getsize(path)


def load_packed(path: str) -> Dataset:
    """Read a file written by :func:`pack_dataset`, verifying it."""
    try:
        data = read_npz(path)
        manifest = json.loads(str(data.pop("manifest")))
        config = DatasetConfig.from_dict(manifest["config"])
    except (ValueError, KeyError) as exc:
        raise ValueError(f"{path} is not a readable packed sca-gym dataset ({exc})") from exc
    n, dim = len(data["label"]), submodel(config.submodel).dim
    if data["features"].shape != (n, dim):
        raise ValueError(f"{path}: features have shape {data['features'].shape}, expected "
                         f"({n}, {dim})")
    features = data["features"]
    if config.quantize is not None:
        features = ((features.astype(np.float64) + 0.5) / 2**config.quantize)
    return Dataset(features=features.astype(np.float32), label=data["label"],
                   distance=data["distance_um"].astype(np.float32) * np.float32(1e-6),
                   pair=data["pair"], bucket=data["bucket"], source=data["source"],
                   manifest=manifest)
