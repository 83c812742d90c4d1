"""Balanced, resumable self-collision datasets (paper Section IV-A).

>>> from sca_gym.dataset import DatasetConfig, generate_dataset, load_dataset
>>> generate_dataset(DatasetConfig(submodel=1, size=10_000), "data/sm01", workers=2)
>>> data = load_dataset("data/sm01")   # features (N, 14), label, distance, ...
"""

from .config import BUCKETS, RATIOS, DatasetConfig
from .generate import generate_dataset
from .load import load_dataset, load_datasets
from .pack import pack_dataset
from .sampler import generate_chunk
from .store import CorruptChunk, Dataset

__all__ = ["BUCKETS", "RATIOS", "CorruptChunk", "Dataset", "DatasetConfig",
           "generate_chunk", "generate_dataset", "load_dataset", "load_datasets",
           "pack_dataset"]
