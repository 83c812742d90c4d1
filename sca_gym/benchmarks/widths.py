"""``sca-gym bench widths``: what wider networks cost on the fused native kernel.

Gamma and its gradient of all ten submodels for one posture, native float32 (what
``Boundary.load()`` gives, and the IK, the filter and the planners), for networks of several
hidden widths with random weights (speed does not depend on the values), side by side
in one process, rounds interleaved; the ratio to the paper's 50-30-10 is the figure to
quote. A width alone is the cost of giving it to every submodel; "on 1" and "on 1, 2,
3" give it to those submodels only, the others keeping 50-30-10: the single-posture
kernel runs each submodel at its own width, so a wider arm network costs the arms
alone. Model folders (``models``: the shipped set, a set with networks on point
distances) are timed in the same rounds, with their batch throughput of Gamma alone
beside.
"""

from __future__ import annotations

import time

import numpy as np

from ..boundary import Boundary
from ..learning.network import Network
from ..robot import ICub
from ..submodels import SUBMODELS
from .timing import emit

WIDTHS = ((50, 30, 10), (64, 32, 16), (96, 48, 24), (128, 64, 32))
#: the submodels given a wider network in the mixed rows (the arm submodels)
WIDE_ON = ((1,), (1, 2, 3))


def _boundary(robot: ICub, hidden: tuple[int, ...], rng, wide_on=None) -> Boundary:
    nets = {}
    for sm in SUBMODELS:
        widths = (sm.dim, *(hidden if wide_on is None or sm.number in wide_on
                             else WIDTHS[0]), 2)
        nets[sm.number] = Network(
            [rng.normal(scale=1 / np.sqrt(a), size=(b, a))
             for a, b in zip(widths[:-1], widths[1:], strict=True)],
            [np.zeros(b) for b in widths[1:]])
    return Boundary(nets, robot, backend="native", dtype=np.float32)


def run(robot: ICub | None = None, widths=WIDTHS, postures: int = 64, rounds: int = 30,
        seed: int = 0, out: str | None = None, models: tuple[str, ...] = (),
        batch: int = 100_000) -> dict:
    robot = robot or ICub()
    rng = np.random.default_rng(seed)
    boundaries = {tuple(h): _boundary(robot, tuple(h), rng) for h in widths}
    for h in widths[1:]:
        for on in WIDE_ON:
            boundaries[(tuple(h), on)] = _boundary(robot, tuple(h), rng, on)
    for folder in models:
        boundaries[folder] = Boundary.load(folder, robot=robot, dtype=np.float32)
    q = robot.sample(postures, seed).astype(np.float32)
    for b in boundaries.values():
        b.gamma_and_grad(q[0])  # compile and warm
    times = {h: [] for h in boundaries}
    for _ in range(rounds):
        for h, b in boundaries.items():
            t = time.perf_counter()
            for row in q:
                b.gamma_and_grad(row)
            times[h].append((time.perf_counter() - t) / postures * 1e6)
    base = np.array(times[next(iter(boundaries))])
    report = {"benchmark": "fused native float32 Gamma + gradient, one posture, all ten "
                           "submodels at each width", "postures": postures, "rounds": rounds,
              "widths": {_name(h): {
                  "median_us": float(np.median(t)),
                  "ratio_to_first": float(np.median(np.array(t) / base))}
                  for h, t in times.items()}}
    qb = robot.sample(batch, seed + 1).astype(np.float32)
    for folder in models:  # Gamma alone over a batch, the checkers' batch figure
        b = boundaries[folder]
        b.gamma(qb[:1000])
        t = time.perf_counter()
        b.gamma(qb)
        report["widths"][folder]["batch_postures_per_s"] = batch / (time.perf_counter() - t)
        report["widths"][folder]["kernel"] = b.kernel
    return emit(report, _table, out, None, None)


def _name(key) -> str:
    if isinstance(key, str):
        return key
    if isinstance(key[0], tuple):
        return f"{'-'.join(map(str, key[0]))} on {', '.join(map(str, key[1]))}"
    return "-".join(map(str, key))


def _table(report: dict) -> None:
    print(f"{'hidden widths or models':<40}{'median us':>11}{'ratio':>8}{'batch /s':>12}")
    for name, r in report["widths"].items():
        batch = r.get("batch_postures_per_s")
        print(f"{name:<40}{r['median_us']:>11.2f}{r['ratio_to_first']:>8.2f}"
              f"{'' if batch is None else f'{batch:12.3g}'}")
