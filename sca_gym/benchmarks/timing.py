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


def emit(report: dict, table, out: str | None, plot: str | None, plotter) -> dict:
    """Print ``report`` with ``table``, write it as JSON to ``out`` and draw it with
    ``plotter`` to ``plot`` (each when given); returns the report."""
    from ..io import write_json

    table(report)
    if out:
        write_json(report, out)
    if plot:
        plotter(report, plot)
    return report
