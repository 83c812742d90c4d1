"""Drawing one chunk of labelled postures (paper Section IV-A, plus balancing).

A chunk is filled from batches of *proposals*, each labelled by the exact
:class:`~sca_gym.MeshChecker` (distance exact below the near threshold):

* **uniform** proposals: the submodel's features uniform in [0, 1] (its joints uniform
  within their limits), every other joint at :meth:`ICub.zero`; for a dataset drawn
  around anchors (``config.around``, :mod:`sca_gym.dataset.anchors`), an anchor plus
  Gaussian noise of a log-uniform scale in ``config.spread``, reflected into [0, 1],
  in their place (they keep the name: they are the draws the buckets sample);
* **perturbed** proposals (``balance="perturb"``): a posture already found below the
  near threshold in this chunk, plus Gaussian noise of a log-uniform scale in
  [0.01, 0.1] (normalised units), reflected back into [0, 1]. They are used only while
  some bucket's measured uniform acceptance rate is below ``min_uniform_rate``, and
  make up half of each batch then (three quarters once only such buckets are
  left, the last quarter staying uniform to find new seeds). Every uniform posture
  below the near threshold founds a *family*; its perturbed descendants are seeds in
  turn, but a family contributes at most ``family`` perturbed records, so the records
  descend from many independent uniform postures and cover the whole boundary region,
  not the neighbourhood of the first few found. Perturbations target the
  short buckets: seeds are collided postures for the collided bucket, near ones for the
  near bucket.

Buckets: *collided* takes d < margin, *near* takes margin <= d < near, *free* takes any
uniform proposal with d >= margin (no distance requirement; perturbed proposals never
go there, so the free bucket stays a sample of the uniform free space).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..labels import LABEL_COLLIDED, LABEL_NEAR, classify
from ..mesh_checker import MeshChecker
from ..robot import ICub
from ..submodels import Submodel, submodel
from .config import DatasetConfig

SOURCE_UNIFORM, SOURCE_PERTURBED = 0, 1
SOURCES = ("uniform", "perturbed")
BATCH = 64  #: proposals labelled per step
POOL = 4096  #: boundary postures kept as perturbation seeds
_SIGMA = (0.01, 0.1)  #: range of the perturbation scale, normalised units
_WARMUP = 128  #: uniform proposals before acceptance rates are trusted


def chunk_seed(config: DatasetConfig, index: int) -> np.random.SeedSequence:
    """The seed of chunk ``index``: independent of workers and backend."""
    return np.random.SeedSequence([config.seed, index])


def _reflect(x: np.ndarray) -> np.ndarray:
    x = np.mod(x, 2.0)
    return np.where(x > 1.0, 2.0 - x, x)


def _snap(x: np.ndarray, bits: int | None) -> np.ndarray:
    """Round to float32 (the stored precision) or to grid cell centres."""
    if bits is not None:
        levels = 2**bits
        x = (np.minimum(np.floor(x * levels), levels - 1) + 0.5) / levels
    return x.astype(np.float32)


def submodel_postures(robot: ICub, sm: Submodel, x: np.ndarray) -> np.ndarray:
    """Postures (N, 29) in radians for a submodel's features ``x`` (N, dim) in [0, 1],
    every other joint at the held posture :meth:`ICub.zero`, as the data is drawn."""
    q = np.tile(robot.zero(), (len(x), 1))
    f = sm.features
    q[:, f] = robot.lower[f] + np.asarray(x, dtype=np.float64) * (robot.upper - robot.lower)[f]
    return q


def _base_draws(rng: np.random.Generator, m: int, dim: int, anchors: np.ndarray | None,
                spread: tuple[float, float]) -> np.ndarray:
    """``m`` proposals (m, dim): uniform, or around randomly picked anchors."""
    if anchors is None:
        return rng.random((m, dim))
    pick = anchors[rng.integers(0, len(anchors), m)]
    sigma = np.exp(rng.uniform(*np.log(spread), (m, 1)))
    return _reflect(pick + sigma * rng.standard_normal((m, dim)))


def generate_chunk(config: DatasetConfig, index: int, checker: MeshChecker,
                   anchors: np.ndarray | None = None) -> dict:
    """Records of chunk ``index``: a dict of arrays ``features`` (n, dim) float32,
    ``label`` (n,) int8 (0 collided, 1 near, 2 free), ``distance`` (n,) float32 in
    metres (exact below ``config.near``, a lower bound above), ``pair`` (n,) int16 index
    into the submodel's checked pairs, ``bucket`` and ``source`` (n,) int8; and
    ``stats``, a JSON-ready dict of proposals and acceptance. ``anchors``: the
    anchors' features (n_anchors, dim) of a dataset drawn around them."""
    if config.around is not None:
        from .anchors import digest

        if anchors is None or digest(anchors) != config.around:
            raise ValueError(f"this dataset is drawn around anchors {config.around}; "
                             f"pass those anchors")
    elif anchors is not None:
        raise ValueError("anchors given for a dataset of uniform proposals (around=None)")
    if not config.near <= checker.cutoff < math.inf:
        raise ValueError(f"the checker's cutoff {checker.cutoff} m must be finite and at "
                         f"least the near threshold {config.near} m")
    sm = submodel(config.submodel)
    robot = checker.robot
    rng = np.random.default_rng(chunk_seed(config, index))
    rows = config.chunk_rows(index)
    need = np.array(config.quotas(rows))
    pair_index = {p: i for i, p in enumerate(checker.pairs[sm.number])}

    out = {k: [] for k in ("features", "label", "distance", "pair", "bucket", "source")}
    # Perturbation seeds per label (collided, near): features and family (the uniform
    # posture each descends from); ring buffers of POOL entries.
    pools = [np.empty((POOL, sm.dim), dtype=np.float32) for _ in range(2)]
    roots = [np.empty(POOL, dtype=np.int64) for _ in range(2)]
    pool_n = [0, 0]
    family: list[int] = []  # records accepted per family
    uniform_labels = np.zeros(3, dtype=np.int64)  # uniform proposals per label
    proposed = np.zeros(2, dtype=np.int64)
    accepted = np.zeros((3, 2), dtype=np.int64)  # bucket x source
    t0 = time.perf_counter()

    def slow(bucket: int) -> bool:
        n = uniform_labels.sum()
        if n < _WARMUP:
            return False
        hits = uniform_labels[bucket] if bucket < 2 else n - uniform_labels[LABEL_COLLIDED]
        return hits / n < config.min_uniform_rate

    def eligible(b: int) -> np.ndarray:
        n = min(pool_n[b], POOL)
        counts = np.asarray(family)[roots[b][:n]] if n else np.zeros(0)
        return np.flatnonzero(counts < config.family)

    while need.sum() > 0 and proposed.sum() < config.budget * rows:
        m = min(BATCH, int(need[2])) if config.uniform else BATCH
        # Perturb around postures of the buckets that uniform sampling fills too slowly:
        # half of the batch while other buckets still want uniform proposals, three
        # quarters once only slow buckets are left; none while every family is spent.
        n_pert, seeds_of = 0, {}
        if config.balance == "perturb":
            targets = [b for b in (0, 1) if need[b] > 0 and slow(b)]
            seeds_of = {b: eligible(b) for b in (0, 1)} if targets else {}
            if targets and any(seeds_of[b].size for b in (0, 1)):
                rest = any(need[b] > 0 and b not in targets for b in range(3))
                n_pert = m // 2 if rest else m - m // 4
        uniform = _base_draws(rng, m, sm.dim, anchors, config.spread)
        if config.at_limits > 0.0:  # some joints at a limit (the draws only then)
            at = rng.random(uniform.shape) < config.at_limits
            uniform[at] = rng.integers(0, 2, int(at.sum()))
        x = uniform.copy()
        parent = np.full(m, -1, dtype=np.int64)
        if n_pert:
            weights = np.array([need[b] if b in targets else 0 for b in (0, 1)], float)
            weights = np.where([seeds_of[b].size > 0 for b in (0, 1)], weights, 0.0)
            if weights.sum() == 0:  # the short bucket's pool is spent: use the other one
                weights = np.array([seeds_of[b].size > 0 for b in (0, 1)], float)
            which = rng.choice(2, n_pert, p=weights / weights.sum())
            slots = m - n_pert + np.arange(n_pert)
            for b in (0, 1):
                sel = slots[which == b]
                if sel.size == 0:
                    continue
                pick = seeds_of[b][rng.integers(0, seeds_of[b].size, sel.size)]
                sigma = np.exp(rng.uniform(*np.log(_SIGMA), (sel.size, 1)))
                x[sel] = _reflect(pools[b][pick] + sigma * rng.standard_normal(
                    (sel.size, sm.dim)))
                parent[sel] = roots[b][pick]
            # No family gets more perturbations than it may still contribute; the
            # slots over its allowance keep their uniform draw.
            for root in np.unique(parent[slots]):
                over = slots[parent[slots] == root][config.family - family[root]:]
                parent[over] = -1
                x[over] = uniform[over]
        source = (parent >= 0).astype(np.int8)
        x = _snap(x, config.quantize)
        q = submodel_postures(robot, sm, x)
        # Screen the batch with bounding spheres: a proposal whose bound is at least the
        # checker's cutoff gets exactly the checker's answer without an FCL call.
        dist, pair = checker.sphere_bounds(q, sm.number)
        close = np.flatnonzero(dist < checker.cutoff)
        if close.size:
            d, pairs = checker.query(q[close], [sm.number])
            dist[close] = d[:, 0]
            pair[close] = [pair_index[tuple(p[0])] for p in pairs]
        label = classify(dist, config.margin, config.near)
        proposed += np.bincount(source, minlength=2)
        uniform_labels += np.bincount(label[source == SOURCE_UNIFORM], minlength=3)
        for i in range(m):
            lab, src = int(label[i]), int(source[i])
            root = int(parent[i])
            if lab != 2:  # below the near threshold: a perturbation seed
                if root < 0:  # a uniform posture starts a new family
                    root = len(family)
                    family.append(0)
                slot = pool_n[lab] % POOL
                pools[lab][slot], roots[lab][slot] = x[i], root
                pool_n[lab] += 1
            if config.uniform:
                bucket = 2
            elif lab == LABEL_COLLIDED:
                bucket = 0
            elif lab == LABEL_NEAR and need[1] > 0:
                bucket = 1
            else:
                bucket = 2 if src == SOURCE_UNIFORM else -1
            if (bucket < 0 or need[bucket] == 0
                    or (src == SOURCE_PERTURBED and family[root] >= config.family)):
                continue
            need[bucket] -= 1
            accepted[bucket, src] += 1
            if src == SOURCE_PERTURBED:
                family[root] += 1
            out["features"].append(x[i])
            out["label"].append(lab)
            out["distance"].append(dist[i])
            out["pair"].append(pair[i])
            out["bucket"].append(bucket)
            out["source"].append(src)

    n = len(out["label"])
    records = {
        "features": np.array(out["features"], dtype=np.float32).reshape(n, sm.dim),
        "label": np.array(out["label"], dtype=np.int8),
        "distance": np.array(out["distance"], dtype=np.float32),
        "pair": np.array(out["pair"], dtype=np.int16),
        "bucket": np.array(out["bucket"], dtype=np.int8),
        "source": np.array(out["source"], dtype=np.int8),
    }
    records["stats"] = {
        "index": index,
        "rows": rows,
        "records": n,
        "shortfall": need.tolist(),
        "proposed": dict(zip(SOURCES, proposed.tolist(), strict=True)),
        "uniform_labels": uniform_labels.tolist(),
        "accepted": accepted.tolist(),
        "families": len(family),
        "seconds": time.perf_counter() - t0,
    }
    return records
