"""``sca-gym bench dataset``: labelled samples per second per core, every submodel.

For each submodel, one chunk is drawn in this process (one core) twice, side by side:
with the balancing heuristic (the default) and with plain rejection sampling (the
paper's method; its budget of proposals per record bounds the run, and the buckets it
leaves short are reported). Labels are the exact MeshChecker labels in both.
"""

from __future__ import annotations

import platform
import time

from ..dataset.config import DatasetConfig
from ..dataset.sampler import generate_chunk
from ..io import write_json
from ..mesh_checker import MeshChecker
from ..robot import ICub
from ..submodels import SUBMODELS


def _rate(config: DatasetConfig, checker: MeshChecker) -> dict:
    t = time.perf_counter()
    stats = generate_chunk(config, 0, checker)["stats"]
    seconds = time.perf_counter() - t
    return {"records": stats["records"], "seconds": seconds,
            "records_per_s": stats["records"] / seconds,
            "proposals": sum(stats["proposed"].values()), "shortfall": stats["shortfall"]}


def run(robot: ICub, records: int = 2000, seed: int = 0, out: str | None = None) -> int:
    checker = MeshChecker(robot)
    rows = {}
    print(f"labelled records/s on one core ({platform.processor() or platform.machine()}), "
          f"{records} records per submodel (rejection: {records // 4}), seed {seed}")
    print(f"{'SM':>3}{'balanced [rec/s]':>18}{'proposals':>11}{'rejection [rec/s]':>19}"
          f"{'short (c/n/f)':>16}{'ratio':>8}")
    for sm in SUBMODELS:
        base = dict(submodel=sm.number, seed=seed, robot=robot.model_name)
        fast = _rate(DatasetConfig(size=records, chunk_size=records, **base), checker)
        plain = _rate(DatasetConfig(size=records // 4, chunk_size=records // 4,
                                    balance="none", **base), checker)
        rows[sm.number] = {"balanced": fast, "rejection": plain}
        print(f"{sm.number:>3}{fast['records_per_s']:>18.0f}{fast['proposals']:>11}"
              f"{plain['records_per_s']:>19.0f}{'/'.join(map(str, plain['shortfall'])):>16}"
              f"{fast['records_per_s'] / plain['records_per_s']:>7.1f}x")
    slowest = min(r["balanced"]["records_per_s"] for r in rows.values())
    print(f"slowest submodel: {slowest:.0f} labelled records/s per core")
    if out:
        write_json({"records": records, "seed": seed, "per_submodel": rows,
                    "slowest_records_per_s": slowest}, out)
    return 0
