"""Exact self-collision distances of the iCub from its triangle meshes (python-fcl).

:class:`MeshChecker` is the ground truth of the library: datasets are labelled with it
and every learned model is judged against it. For each submodel it returns the minimum
distance over the submodel's checked link pairs (``collision_pairs.json``).

Cascade (default): a pair's exact mesh distance is computed only when its cheaper lower
bounds (bounding spheres, then convex hulls) are below ``cutoff`` (default: the near
threshold, 5 cm) and below the best exact distance found so far for that submodel
(branch and bound, pairs visited by increasing hull distance). Hence

* a distance below ``cutoff`` is exact, with the pair that attains it;
* a distance at or above ``cutoff`` is a lower bound of the true distance (itself
  >= ``cutoff``), so labels (collided < 1 cm, near < 5 cm, free) are exact.

For labels only (:meth:`MeshChecker.labels`), a pair whose hull bound is at least the
collided threshold and whose vertex upper bound (:meth:`CollisionScene.vertex_bound`) is
below the near threshold is near without an exact distance: about 40 % of the exact
distances of a whole-body label are saved that way, with the labels unchanged.

``cutoff=math.inf`` gives exact distances everywhere; ``cascade=False`` computes every
pair's mesh distance (the brute-force reference). Overlapping meshes report 0: FCL gives
no penetration depth for triangle meshes.

Threads: one checker may be shared; its FCL scene holds one posture at a time, so its
queries take turns under a lock (FCL holds the GIL anyway: for parallel checking, use
one checker per process, as the dataset generators do).
"""

from __future__ import annotations

import heapq
import math
import threading
from collections.abc import Iterable

import numpy as np

from .checks import check_number
from .collision_pairs import load_pairs
from .geometry import check_geometry
from .labels import COLLIDED, NEAR, classify
from .pair_bounds import load_tables
from .robot import ICub
from .scene import CollisionScene
from .submodels import SUBMODELS

__all__ = ["COLLIDED", "NEAR", "MeshChecker"]

SPHERE, HULL = 0, 1  #: which lower bound keys a pair in the branch and bound


class MeshChecker:
    """Minimum mesh distance per submodel.

    Args:
        robot: the robot; its collision meshes are loaded into FCL (about a second).
        pairs_file: checked pairs; default: the file shipped for this robot model.
        cascade: use the bound cascade (True) or brute force over all pairs (False).
        cutoff: distances at or above it need not be exact (see the module docs).
        tables: certified distance tables of two-joint pairs
            (:mod:`sca_gym.pair_bounds`) used by labels: a file, None for the shipped
            one (if any), or False for none. Exact geometry only.
        geometry: the ground truth's collision geometry (:data:`sca_gym.geometry.
            GEOMETRIES`): "exact" meshes, or hands as envelopes ("hand-hull",
            "hand-box").
    """

    def __init__(self, robot: ICub | None = None, pairs_file: str | None = None,
                 cascade: bool = True, cutoff: float = NEAR,
                 tables: str | bool | None = None, geometry: str = "exact") -> None:
        self.robot = robot or ICub()
        self.geometry = check_geometry(geometry)
        self.pairs = load_pairs(self.robot, pairs_file)
        # the certified tables hold exact-mesh distances: no use for another geometry
        self.tables = {} if tables is False or geometry != "exact" else load_tables(
            self.robot, tables if isinstance(tables, str) else None)
        self.scene = CollisionScene(self.robot, geometry=geometry)
        self.cascade = cascade
        self.cutoff = (check_number("cutoff", cutoff, positive=True, allow_inf=True)
                       if cascade else math.inf)
        self._lock = threading.Lock()  # the scene holds one posture at a time
        index = self.scene.index
        self._pairs = {k: (np.array([index[a] for a, _ in p], dtype=int),
                           np.array([index[b] for _, b in p], dtype=int))
                       for k, p in self.pairs.items()}
        self._fk: dict = {}  # per submodel: batch kinematics of its links, for screening
        # every submodel's pairs end to end: sphere bounds in one numpy call per posture
        ends = np.cumsum([0] + [len(a) for a, _ in self._pairs.values()])
        self._slices = {k: slice(ends[j], ends[j + 1]) for j, k in enumerate(self._pairs)}
        self._all_a = np.concatenate([a for a, _ in self._pairs.values()])
        self._all_b = np.concatenate([b for _, b in self._pairs.values()])
        # per submodel: the table of each pair, or None
        self._tables = {k: [self.tables.get(p) for p in ps] for k, ps in self.pairs.items()}

    def sphere_bounds(self, q: np.ndarray, submodel: int) -> tuple[np.ndarray, np.ndarray]:
        """Bounding-sphere lower bounds for a batch, without FCL: ``(bound, pair)``, the
        smallest bound over the submodel's pairs (N,) in metres and the index of its
        pair. Where ``bound >= cutoff`` it is exactly what :meth:`query` returns (no
        pair gets closer than the cutoff), so callers may skip :meth:`query` there.

        ``q``: (N, 29) validated postures (radians)."""
        if submodel not in self._fk:
            from .batch_kinematics import BatchForwardKinematics

            ia, ib = self._pairs[submodel]
            used = np.unique(np.concatenate([ia, ib]))
            links = [self.scene.links[i] for i in used]
            slot = {int(g): i for i, g in enumerate(used)}
            self._fk[submodel] = (BatchForwardKinematics(self.robot, links),
                                  self.scene._center[used], self.scene._radius[used],
                                  np.array([slot[int(i)] for i in ia]),
                                  np.array([slot[int(i)] for i in ib]))
        fk, center, radius, a, b = self._fk[submodel]
        poses = fk.poses(q)
        centers = np.einsum("nlij,lj->nli", poses[:, :, :3, :3], center) + poses[:, :, :3, 3]
        gap = np.linalg.norm(centers[:, a] - centers[:, b], axis=2)
        bounds = np.maximum(gap - radius[a] - radius[b], 0.0)
        best = np.argmin(bounds, axis=1)
        return bounds[np.arange(len(q)), best], best

    @property
    def submodels(self) -> tuple[int, ...]:
        return tuple(sm.number for sm in SUBMODELS)

    def _select(self, submodels: Iterable[int] | None) -> list[int]:
        if submodels is None:
            return list(self.submodels)
        chosen = list(submodels)
        unknown = [k for k in chosen if isinstance(k, bool | np.bool_)
                   or not isinstance(k, int | np.integer) or k not in self._pairs]
        if unknown:
            raise ValueError(f"unknown submodels {unknown}; use numbers 1 to 10")
        return [int(k) for k in chosen]

    # -- one posture -------------------------------------------------------------------
    def _submodel_distance(self, k: int, levels: tuple[float, float] | None,
                           spheres: np.ndarray | None) -> tuple[float, int]:
        """(distance, pair index) of submodel k at the scene's current posture, given its
        pairs' sphere bounds (None for brute force).

        With ``levels = (collided, near)`` only the label must come out exact: a pair
        whose hull bound is at least ``collided`` and whose vertex upper bound is below
        ``near`` is near without its exact distance; once a pair is known below
        ``near``, only pairs that could be below ``collided`` are still looked at, and
        the search stops at the first pair below ``collided``.
        """
        scene = self.scene
        ia, ib = self._pairs[k]
        if not self.cascade:
            d = [scene.mesh_distance(a, b) for a, b in zip(ia, ib, strict=True)]
            best = int(np.argmin(d))
            return d[best], best
        near = np.flatnonzero(spheres < self.cutoff)
        if near.size == 0:
            best = int(np.argmin(spheres))
            return float(spheres[best]), best
        # Best-first branch and bound: a pair enters keyed by its sphere bound; popped,
        # it gets its hull bound and re-enters; popped again, it is decided (table,
        # vertex bound or exact distance). It is left out once its key reaches
        # min(best exact distance, limit), so hulls are only computed where they matter.
        heap = [(float(spheres[i]), SPHERE, int(i)) for i in near]
        heapq.heapify(heap)
        hulls: dict[int, float] = {}
        best_d, best_i, limit = math.inf, -1, self.cutoff
        while heap and heap[0][0] < min(best_d, limit):
            key, stage, i = heapq.heappop(heap)
            table = self._tables[k][i] if levels is not None else None
            if table is not None:  # a certified range may decide the label outright
                low, high = table.bounds(scene.q)
                if high < levels[0]:
                    best_d, best_i = high, i
                    break
                if low >= levels[1] or (best_d < levels[1] and low >= levels[0]):
                    hulls[i] = max(hulls.get(i, 0.0), low)  # its bound if nothing is near
                    continue  # cannot change the label
                if low >= levels[0] and high < levels[1]:
                    best_d, best_i, limit = min(best_d, high), i, levels[0]
                    continue
            if stage == SPHERE:
                hulls[i] = scene.hull_distance(ia[i], ib[i])
                heapq.heappush(heap, (hulls[i], HULL, i))
                continue
            if levels is not None and levels[0] < levels[1] <= best_d and key >= levels[0]:
                # The pair cannot be collided; if two of its surface points are closer
                # than ``near``, it is near, with no exact distance needed (the vertex
                # bound stands in for it: only the label is asked for).
                upper = scene.vertex_bound(ia[i], ib[i])
                if upper < levels[1]:
                    best_d, best_i, limit = upper, i, levels[0]
                    continue
            d = scene.mesh_distance(ia[i], ib[i])
            if d < best_d:
                best_d, best_i = d, i
            if levels is not None:
                if best_d < levels[0]:
                    break
                if best_d < levels[1]:
                    limit = levels[0]
        if best_d < self.cutoff:
            return best_d, best_i
        # Nothing closer than the cutoff: report the smallest lower bound known.
        bounds = spheres.copy()
        for i, h in hulls.items():
            bounds[i] = max(bounds[i], h)
        if best_i >= 0:
            bounds[best_i] = best_d
        best = int(np.argmin(bounds))
        return float(bounds[best]), best

    def _query(self, q: np.ndarray, chosen: list[int],
               levels: tuple[float, float] | None = None) -> tuple[np.ndarray, list]:
        with self._lock:
            return self._query_locked(q, chosen, levels)

    def _query_locked(self, q: np.ndarray, chosen: list[int],
                      levels: tuple[float, float] | None) -> tuple[np.ndarray, list]:
        self.scene.set_posture(q)
        spheres = self.scene.lower_bounds(self._all_a, self._all_b) if self.cascade else None
        dist, pairs = np.empty(len(chosen)), []
        for j, k in enumerate(chosen):
            dist[j], i = self._submodel_distance(
                k, levels, None if spheres is None else spheres[self._slices[k]])
            pairs.append(self.pairs[k][i])
        return dist, pairs

    # -- public API --------------------------------------------------------------------
    def query(self, q: object, submodels: Iterable[int] | None = None, clip: bool = False,
              levels: tuple[float, float] | None = None) -> tuple[np.ndarray, list]:
        """Distances and closest pairs: ``(d, pairs)`` with ``d`` of shape (K,) or (N, K)
        (K = number of submodels asked, default all 10, in metres) and ``pairs`` the
        attaining ``(link_a, link_b)`` per entry (a list, or a list of lists).

        ``levels=(collided, near)`` trades exact distances for speed: only the label
        of each distance (below collided, below near, or not) is then guaranteed."""
        q = self.robot.check_posture(q, clip)
        chosen = self._select(submodels)
        if levels is not None:
            self.check_levels(levels)
            if not self.cascade:
                levels = None
        if q.ndim == 1:
            return self._query(q, chosen, levels)
        results = [self._query(row, chosen, levels) for row in q]
        return np.array([r[0] for r in results]), [r[1] for r in results]

    def check_levels(self, levels: tuple[float, float]) -> None:
        """ValueError unless ``levels = (collided, near)`` are finite with
        ``0 < collided <= near <= cutoff`` (above the cutoff, distances are bounds)."""
        if len(levels) != 2:
            raise ValueError(f"label thresholds must be (collided, near), got {levels}")
        collided, near = (check_number(n, v, positive=True)
                          for n, v in zip(("collided threshold", "near threshold"), levels,
                                          strict=True))
        if collided > near:
            raise ValueError(f"label thresholds out of order: collided {collided} m > "
                             f"near {near} m")
        if near > self.cutoff:
            raise ValueError(f"label thresholds {tuple(levels)} exceed the cutoff="
                             f"{self.cutoff} m, above which distances are lower bounds; "
                             "build MeshChecker(cutoff=...) higher")

    def distances(self, q: object, submodels: Iterable[int] | None = None,
                  clip: bool = False) -> np.ndarray:
        """Minimum distance per submodel (m), (10,) or (N, 10); see the module docs on
        which values are exact."""
        return self.query(q, submodels, clip)[0]

    def closest_pairs(self, q: object, submodels: Iterable[int] | None = None,
                      clip: bool = False) -> list:
        """The link pair attaining each submodel's distance."""
        return self.query(q, submodels, clip)[1]

    def labels(self, q: object, submodels: Iterable[int] | None = None, clip: bool = False,
               collided: float = COLLIDED, near: float = NEAR) -> np.ndarray:
        """Label per submodel: 0 collided (< 1 cm), 1 near (< 5 cm), 2 free; (10,) or
        (N, 10). Exact, and faster than :meth:`distances` (see :meth:`query`)."""
        d = self.query(q, submodels, clip, levels=(collided, near))[0]
        return classify(d, collided, near)

    def in_collision(self, q: object, threshold: float = COLLIDED, clip: bool = False
                     ) -> bool | np.ndarray:
        """True where any submodel is closer than ``threshold`` (1 cm: collided)."""
        d = self.query(q, clip=clip, levels=(threshold, threshold))[0]
        hit = (d < threshold).any(axis=-1)
        return bool(hit) if d.ndim == 1 else hit

    def collided_links(self, q: object, threshold: float = COLLIDED, clip: bool = False
                       ) -> list[str]:
        """Sorted names of the links in each submodel's closest pair where that pair is
        closer than ``threshold`` (m), for one posture (29,): the links to draw red.
        ``threshold`` must not exceed ``cutoff``: above it the pairs are those of lower
        bounds, not the closest ones."""
        self.check_levels((threshold, threshold))
        d, pairs = self.query(q, clip=clip)
        if d.ndim != 1:
            raise ValueError("collided_links takes one posture (29,), got a batch")
        return sorted({link for dist, pair in zip(d, pairs, strict=True) if dist < threshold
                       for link in pair})

    def is_near(self, q: object, clip: bool = False) -> bool | np.ndarray:
        """True where any submodel is closer than the near threshold (5 cm)."""
        return self.in_collision(q, NEAR, clip)
