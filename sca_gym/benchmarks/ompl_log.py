"""Reading OMPL's benchmark log format (``ompl.tools.Benchmark.saveResultsToFile``).

The log holds, per planner, its common properties and one row of run properties per
run (``time``: the solve, ``simplification time``: the path simplification after it,
both in seconds, measured by OMPL itself), then optional progress properties. This is
the format ``ompl_benchmark_statistics`` turns into Planner Arena's database; reading it
back lets a report quote exactly the figures those tools show.
"""

from __future__ import annotations

import re

_TYPES = {"REAL": float, "INTEGER": int, "BOOLEAN": lambda v: bool(int(v)), "ENUM": int}


def read_log(path: str) -> dict[str, list[dict]]:
    """``{planner name: [run properties, ...]}`` of an OMPL benchmark log; the name is
    the planner's own (the log's ``geometric_`` prefix removed). ValueError on a file
    that is not such a log."""
    with open(path) as fh:
        lines = [line.rstrip("\n") for line in fh]
    try:
        start = next(i for i, line in enumerate(lines) if re.fullmatch(r"\d+ planners", line))
    except StopIteration:
        raise ValueError(f"{path} is not an OMPL benchmark log (no 'N planners' line)"
                         ) from None
    i, out = start + 1, {}
    for _ in range(int(lines[start].split()[0])):
        name = lines[i].removeprefix("geometric_")
        i += 1
        i += 1 + int(lines[i].split()[0])  # common properties
        runs, i = _table(lines, i, path)
        out[name] = runs
        if re.fullmatch(r"\d+ progress properties for each run", lines[i]):
            i += 1 + int(lines[i].split()[0])
            i += 1 + int(lines[i].split()[0])  # their rows
            while lines[i] != ".":
                i += 1
        if lines[i] != ".":
            raise ValueError(f"{path}: expected '.' after planner {name}, line {i + 1}")
        i += 1
    return out


def _table(lines: list[str], i: int, path: str) -> tuple[list[dict], int]:
    m = re.fullmatch(r"(\d+) properties for each run", lines[i])
    if m is None:
        raise ValueError(f"{path}: expected 'N properties for each run' at line {i + 1}")
    names, types = [], []
    for line in lines[i + 1:i + 1 + int(m.group(1))]:
        prop, kind = line.rsplit(" ", 1)
        names.append(prop)
        types.append(_TYPES.get(kind, str))
    i += 1 + len(names)
    n = int(lines[i].split()[0])
    rows = []
    for line in lines[i + 1:i + 1 + n]:
        values = [v.strip() for v in line.split(";")][:len(names)]
        rows.append({k: (t(v) if v not in ("", "inf", "nan") else float(v or "nan"))
                     for k, t, v in zip(names, types, values, strict=True)})
    return rows, i + 1 + n
