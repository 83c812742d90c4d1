"""Timing helpers shared by the benchmarks."""

from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm


def per_posture(fn, postures: np.ndarray, desc: str) -> tuple[np.ndarray, np.ndarray]:
    """``(results, seconds)`` of ``fn`` called on each posture, with a progress bar."""
    out, times = [], []
    for q in tqdm(postures, desc=desc, unit="posture", leave=False):
        t = time.perf_counter()
        out.append(fn(q))
        times.append(time.perf_counter() - t)
    return np.array(out), np.array(times)
