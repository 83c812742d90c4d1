"""Whole-body boundary functions: Gamma of all ten submodels and its gradient in q."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping

import numpy as np

from ..checks import real_array
from ..constraints import FLOOR
from ..learning.model import NETWORKS, BoundaryModel, card_geometry, load_model, model_files
from ..learning.network import Network
from ..learning.points_network import PointsNetwork
from ..robot import ICub
from ..submodels import SUBMODELS, submodel
from .fused import FusedWeights, feature_map
from .kernels import NumbaKernel, NumpyKernel, PointsKernel, TorchKernel
from .points import PointsStage
from .rows import GammaRows

BACKENDS = ("native", "numpy", "torch")  #: "native" is the default; "numba" is its old name
_ALIASES = {"numba": "native"}
#: optional description of a model set: "fallback" (submodel: sibling set whose model it
#: takes), "mirrored" (submodels that have no network of their own and go through their
#: mirror partner's; a missing model file is an error otherwise), "margin_m", "why"
SET_FILE = "set.json"


def models_label(name: str = "icub_v2_5", margin: str = "1cm") -> str:
    """How a report names a model set: ``<name>/nn-<margin>`` for a shipped one, the
    folder itself when ``name`` is one."""
    return name if os.path.isdir(name) else f"{name}/nn-{margin}"


def models_folder(name: str = "icub_v2_5", margin: str = "1cm") -> str:
    """Folder of a shipped model set: ``models/<name>/nn-<margin>``, or ``name`` itself
    when it is a folder."""
    if os.path.isdir(name):
        return name
    import sca_gym.models

    root = os.path.dirname(os.path.abspath(sca_gym.models.__file__))
    folder = os.path.join(root, name, f"nn-{margin}")
    if not os.path.isdir(folder):
        sets = sorted(f"{n}/{m.removeprefix('nn-')}" for n in os.listdir(root)
                      if os.path.isdir(os.path.join(root, n))
                      for m in os.listdir(os.path.join(root, n)) if m.startswith("nn-"))
        raise ValueError(f"no shipped models '{name}' with margin '{margin}'; available: "
                         f"{', '.join(sets) or 'none'}")
    return folder


def _on_z(net, a: np.ndarray, c: np.ndarray, columns: slice | None, size: int):
    """``(network, A, c)`` of a fused output on z = [q, d] (``size`` long): the joint
    map ``(a, c)`` widened with zero columns, and for a points network its distances'
    min-max scaling on ``columns``."""
    wide = np.zeros((a.shape[0], size))
    wide[:, :a.shape[1]] = a
    if columns is None:
        return net, wide, c
    scale = np.zeros((net.n_distances, size))
    span = net.d_hi - net.d_lo
    scale[np.arange(net.n_distances), np.arange(columns.start, columns.stop)] = 1.0 / span
    return net.network, np.vstack([wide, scale]), np.concatenate([c, -net.d_lo / span])


class Boundary:
    """Gamma_k(q) for the ten submodels of the paper (Table I), from learned networks.

    ``Gamma_k > 0``: submodel k free; ``< 0``: collided (closer than the margin the
    networks were trained with). Postures are radians in ``joint_names`` order, (29,) or
    (N, 29); results are (10,) / (N, 10) and gradients (10, 29) / (N, 10, 29), with
    exact zeros for joints a submodel does not use. Mirrored submodels without a
    network of their own go through their partner's network with the mirror map.

    Args:
        networks: per submodel number, its network (mirrored ones may be missing): a
            :class:`Network` on the joints, or a :class:`PointsNetwork` on the joints
            and point distances (:attr:`stage` then computes those, in every kernel).
        robot: the robot whose joint order and limits define the inputs.
        backend: "native" (default: the compiled single-posture path, the C kernel
            where the package built it, else numba loops; batches of Gamma alone in
            the native kernels (float32, and float64 for networks on points), other
            batches in numpy; fastest in float32),
            "numpy" (numpy throughout) or "torch" (batches on ``device``, the points
            stage too (:mod:`.points_torch`); single postures use numpy). "numba" is
            accepted as the old name of "native".
            :attr:`kernel` says which single-posture kernel serves.
        device: torch device for the torch backend ("cpu" or "cuda").
        dtype: np.float32 (default: the fast kernel, Gamma + gradient of the ten
            submodels in ~9 us a posture; gradients within ~1e-6 of float64's) or
            np.float64 (~1.5x slower; for finite-difference checks and the like).
        cards: model cards, kept for reference.
    """

    def __init__(self, networks: Mapping[int, Network], robot: ICub | None = None,
                 backend: str = "native", device: str = "cpu", dtype=np.float32,
                 cards: Mapping[int, dict] | None = None) -> None:
        backend = _ALIASES.get(backend, backend)
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; use one of {BACKENDS}")
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.float32, np.float64):
            raise ValueError(f"dtype must be float32 or float64, got {self.dtype}")
        self.robot = robot or ICub()
        self.joint_names = self.robot.joint_names
        self.submodels = tuple(sm.number for sm in SUBMODELS)
        self.cards = dict(cards or {})
        entries, self.sources = [], {}
        stage = PointsStage(self.robot, self.robot.n_joints)
        for sm in SUBMODELS:
            own = sm.number in networks
            if not own and (sm.mirror_of is None or sm.mirror_of not in networks):
                raise ValueError(f"no network for submodel {sm.number}"
                                 + (f" nor its mirror partner {sm.mirror_of}"
                                    if sm.mirror_of else ""))
            source = sm.number if own else sm.mirror_of
            perm, flip = (None, None) if own else sm.mirror_map
            net = networks[source]
            if net.dim != submodel(source).dim:
                raise ValueError(f"the network of submodel {source} has {net.dim} inputs, "
                                 f"expected {submodel(source).dim}")
            a, c = feature_map(sm.features, self.robot.lower, self.robot.upper,
                               self.robot.n_joints, perm, flip)
            columns = None
            if isinstance(net, PointsNetwork):
                columns = stage.add(len(entries), net.points, submodel(source).features,
                                    mirrored=not own)
            entries.append((net, a, c, columns))
            self.sources[sm.number] = source
        #: the point-distance inputs (None when no network reads points): the kernels
        #: then evaluate the networks on z = [q, d(q)] (see :mod:`.points`)
        self.stage = stage if stage.outputs else None
        entries = [_on_z(net, a, c, columns, stage.size) for net, a, c, columns in entries]
        self.weights = FusedWeights.build(entries).astype(self.dtype)
        if not self.weights.all_finite():
            raise ValueError("a network's weights hold NaN or inf (a diverged training?); "
                             "Gamma would be NaN and every check on it silently pass")
        self.backend = backend
        # filled in by load(): where the networks came from and their margins (m)
        self.folder: str | None = None
        self.margin: float | None = None
        self.margins: dict[int, float] = {}
        self.notes: str | None = None
        self._numpy = NumpyKernel(self.weights)
        if self.stage is not None:
            self._numpy = PointsKernel(self.stage, self._numpy)
        self._numba = None
        if backend == "native":
            try:
                self._numba = NumbaKernel(self.weights, self.stage)
            except ValueError:
                if self.stage is None:
                    raise
                # networks on points without the native kernel: numpy serves them
        self._entry = None if self._numba is None else self._numba.entry
        self._single = self._numba or self._numpy
        self._rows_of: dict[tuple, np.ndarray] = {}
        self._torch = TorchKernel(self.weights, device) if backend == "torch" else None
        if self._torch is not None and self.stage is not None:
            from .points_torch import TorchPointsKernel

            self._torch = TorchPointsKernel(self.stage, self._torch)

    @classmethod
    def load(cls, name: str = "icub_v2_5", margin: str = "1cm", robot: ICub | None = None,
             **kwargs) -> Boundary:
        """The shipped models ``models/<name>/nn-<margin>`` (or a model folder ``name``),
        checked against ``robot`` (a card for another robot, mesh set or joint order is
        refused). Keyword arguments go to :class:`Boundary`."""
        folder = models_folder(name, margin)
        robot = robot or ICub()
        models: dict[int, BoundaryModel] = {}
        # set.json (optional): submodels taken from a sibling model set, and why
        info = {}
        if os.path.exists(os.path.join(folder, SET_FILE)):
            with open(os.path.join(folder, SET_FILE)) as fh:
                info = json.load(fh)
        fallback = {int(k): v for k, v in info.get("fallback", {}).items()}
        mirrored = {int(k) for k in info.get("mirrored", [])}
        for sm in SUBMODELS:
            if sm.number in mirrored:
                if sm.mirror_of is None:
                    raise ValueError(f"{folder}/{SET_FILE} declares submodel {sm.number} "
                                     "mirrored, but it has no mirror partner")
                continue
            source = folder
            if sm.number in fallback and not os.path.exists(model_files(folder,
                                                                        sm.number)[0]):
                source = os.path.join(os.path.dirname(folder), fallback[sm.number])
            # load_model names a missing file: only a declared mirror may lack one
            models[sm.number] = load_model(source, sm.number, robot)
            if models[sm.number].method not in NETWORKS:
                raise ValueError(f"{source}: submodel {sm.number} is a "
                                 f"{models[sm.number].method} model; Boundary fuses "
                                 f"networks (methods {', '.join(NETWORKS)}) only")
        own = {m.margin for k, m in models.items() if k not in fallback}
        if len(own) > 1:
            raise ValueError(f"{folder} mixes models of different margins {sorted(own)}")
        boundary = cls({k: m.network for k, m in models.items()}, robot,
                       cards={k: m.card for k, m in models.items()}, **kwargs)
        boundary.folder = folder
        boundary.margin = info.get("margin_m", own.pop() if own else None)
        boundary.margins = {sm.number: models[boundary.sources[sm.number]].margin
                            for sm in SUBMODELS}
        boundary.notes = info.get("why")
        boundary.geometry  # noqa: B018 (refuses a set that mixes geometries, now)
        return boundary

    @property
    def geometry(self) -> str:
        """Collision geometry of the ground truth every network learned
        (:data:`sca_gym.geometry.GEOMETRIES`; "exact" for networks without cards)."""
        found = {card_geometry(c) for c in self.cards.values()} or {"exact"}
        if len(found) > 1:
            raise ValueError(f"the networks learned different collision geometries "
                             f"{sorted(found)}; load one model set")
        return found.pop()

    def check_truth(self, checker) -> None:
        """Refuse a mesh checker whose collision geometry is not the one the networks
        learned: a checker and a Gamma of other link shapes disagree by design."""
        if checker.geometry != self.geometry:
            raise ValueError(f"the boundary learned the {self.geometry!r} collision "
                             f"geometry, the mesh checker uses {checker.geometry!r}; build "
                             f"MeshChecker(geometry={self.geometry!r})")

    @property
    def kernel(self) -> str:
        """Which single-posture kernel serves: "native C" (built with the package),
        "numba loops" (where it is not built, or ``SCA_GYM_NATIVE=0``) or "numpy"."""
        if self._numba is None:
            return "numpy"
        return "native C" if self._entry is not None else "numba loops"

    def __repr__(self) -> str:
        return (f"Boundary({self.folder or 'networks'!s}, backend={self.backend!r}, "
                f"kernel={self.kernel!r}, dtype={self.dtype.name})")

    @property
    def packed(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The compiled kernel's packed weights ``(params, ints)`` (backend "native"; see
        :mod:`sca_gym.boundary.compiled`), for compiled callers that evaluate Gamma inside
        their own kernels; None for the numpy and torch backends."""
        return None if self._numba is None else (self._numba.params, self._numba.ints)

    # -- input ---------------------------------------------------------------------------
    def _check(self, q):
        if self._torch is not None and not isinstance(q, np.ndarray) and hasattr(q, "device"):
            if q.ndim != 2 or q.shape[1] != len(self.joint_names):
                raise ValueError(f"q must have shape (N, {len(self.joint_names)}), got "
                                 f"{tuple(q.shape)}")
            if not bool(self._torch.torch.isfinite(q).all()):
                raise ValueError("q contains NaN or inf")
            return q, False
        arr = real_array(q, "q").astype(self.dtype, copy=False)
        n = len(self.joint_names)
        if arr.shape != (n,) and (arr.ndim != 2 or arr.shape[1] != n):
            raise ValueError(f"q must have shape ({n},) or (N, {n}) in radians, got "
                             f"{arr.shape}")
        if not np.isfinite(arr).all():
            raise ValueError("q contains NaN or inf")
        return arr, arr.ndim == 1

    def _eval(self, q, grad: bool):
        # one posture as a float array: the native kernel bound to the packing, which
        # converts q to its dtype and checks shape and finiteness itself (~1 us less
        # than the checks here), and answers NotImplemented for any other input
        if self._entry is not None:
            out = self._entry(q, grad)
            if out is not NotImplemented:
                return out
        if (self._numba is not None and type(q) is np.ndarray and q.dtype == self.dtype
                and q.shape == (len(self.joint_names),)):
            return self._numba.single(q, grad)  # checks finiteness inside the kernel
        q, single = self._check(q)
        if single:
            return self._single.single(q, grad)
        if self._torch is not None:
            g, d = self._torch.batch(q, grad)
            if isinstance(q, np.ndarray):
                g = g.cpu().numpy()
                d = d.cpu().numpy() if d is not None else None
            return g, d
        if not grad and self._numba is not None:
            gamma = self._numba.batch_gamma(q)  # the native batch kernel (see there)
            if gamma is not None:
                return gamma, None
        return self._numpy.batch(q, grad)

    # -- public API ----------------------------------------------------------------------
    def gamma(self, q, flag: bool = False):
        """Gamma per submodel, (10,) or (N, 10). With ``flag=True`` also returns whether
        each posture is outside the joint limits (the networks then extrapolate)."""
        g = self._eval(q, False)[0]
        return (g, self.outside_limits(q)) if flag else g

    def gamma_and_grad(self, q):
        """``(Gamma, dGamma/dq)``: (10,), (10, 29) or (N, 10), (N, 10, 29); radians."""
        if self._entry is not None:  # _eval's first branch, one Python call sooner
            out = self._entry(q, True)
            if out is not NotImplemented:
                return out
        return self._eval(q, True)

    def gamma_of(self, q, submodels, grad: bool = False, check: bool = True):
        """Gamma of the chosen submodels only: the ones a planner's joint set moves, say.

        Args:
            q: (29,) or (N, 29) radians.
            submodels: submodel numbers, 1 to 10 (paper Table I), in the order wanted.
            grad: also return dGamma/dq of those submodels.
            check: validate q (shape, finite). With ``check=False`` q must be one
                posture (29,) of dtype :attr:`dtype`, validated by the caller (inner
                loops: OMPL's validity checks), and ~10 us are saved.

        Returns:
            Gamma (k,) or (N, k); with ``grad``, also (k, 29) or (N, k, 29).
        """
        rows = self._submodel_rows(submodels)
        if check:
            g, dg = self._eval(q, grad)
        else:
            g, dg = self._single.single(q, grad)
        if grad:
            return g[..., rows], dg[..., rows, :]
        return g[..., rows]

    def _submodel_rows(self, submodels) -> np.ndarray:
        key = tuple(submodels) if not isinstance(submodels, int) else (submodels,)
        rows = self._rows_of.get(key)
        if rows is None:
            if not key or not all(isinstance(k, (int, np.integer)) and 1 <= k <= 10
                                  for k in key):
                raise ValueError(f"submodels must be numbers 1 to 10, got {submodels!r}")
            rows = self._rows_of[key] = np.asarray(key, dtype=np.int64) - 1
        return rows

    def rows(self, columns=None, margin: float = 0.0, floor: float = FLOOR,
             threaded: bool = False) -> GammaRows:
        """The constraint rows of eq. (6) for the steps of ``columns`` (default: all 29
        joints; -1 for a zero column), kept above ``margin``: a :class:`GammaRows`, which
        returns ``(C, d)`` at each posture from the fastest kernel there is (``threaded``:
        see :class:`GammaRows`)."""
        cols = np.arange(self.robot.n_joints) if columns is None else columns
        return GammaRows(self.packed, self._single.single, self.dtype, self.robot.n_joints,
                         cols, margin, floor, threaded)

    def __deepcopy__(self, memo) -> Boundary:
        """The same Boundary: it is read-only once made (its networks never change; its
        scratch buffers are per thread), so copies share it. Gymnasium deep-copies an
        env's spec, whose kwargs hold the boundary given to ``gym.make``."""
        return self

    def min_gamma(self, q):
        """The smallest Gamma over the submodels, a float or (N,)."""
        g = self.gamma(q)
        m = g.min(-1) if isinstance(g, np.ndarray) else g.min(-1).values
        return float(m) if np.ndim(m) == 0 else m

    def is_free(self, q, margin: float = 0.0):
        """True where every Gamma exceeds ``margin`` (a bool or (N,))."""
        g = self.gamma(q)
        free = (g > margin).all(-1)
        return bool(free) if np.ndim(free) == 0 else free

    def outside_limits(self, q):
        """True where a joint is outside its limits, a bool or (N,)."""
        arr = np.asarray(q.cpu().numpy() if hasattr(q, "cpu") else q, dtype=np.float64)
        out = ((arr < self.robot.lower) | (arr > self.robot.upper)).any(-1)
        return bool(out) if out.ndim == 0 else out
