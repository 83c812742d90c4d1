"""The paper's network on joints and point distances (method ``nn-points``).

The inputs are the submodel's normalised joint features ``x`` (dim,) and the distances
``d`` (D + S,) between points, then between segments, of its two limbs at the posture of ``x``
(:mod:`sca_gym.link_points`), min-max scaled on the training records:

    Gamma(x) = N([x, (d(q(x)) - d_lo) / (d_hi - d_lo)]),   q(x) = lower + x (upper - lower)

on the submodel's joints, the others at 0, with ``N`` the tanh network of
:mod:`sca_gym.learning.network`. Like a plain network it maps features (N, dim) to
Gamma (N,); the fused kernels compute ``d`` themselves (:mod:`sca_gym.boundary.points`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..geometry import check_geometry
from ..link_points import PointDistances
from ..robot import ICub
from ..submodels import submodel
from .network import Network

#: records per chunk of forward kinematics (memory: ~2 kB a record)
CHUNK = 50_000


@dataclass
class PointsNetwork:
    """A :class:`Network` on ``[x, scaled d]`` for one limb-versus-limb submodel.

    Attributes:
        network: the tanh network, ``dim + D`` inputs.
        number: the submodel (1, 2, 3 or 8: two limbs).
        pairs: (D, 2) point pairs (:class:`~sca_gym.link_points.PointDistances`).
        d_lo, d_hi: (D + S,) metres, the scaling of the distances.
        segment_pairs: (S, 2) segment pairs, after the point pairs in the inputs.
        geometry: the ground-truth geometry whose collision shapes carry the points
            (:func:`sca_gym.link_points.limb_points`; the model card's
            ``architecture.points_geometry``, "exact" where it names none).
    """

    network: Network
    number: int
    pairs: np.ndarray
    d_lo: np.ndarray
    d_hi: np.ndarray
    robot: ICub | None = None
    segment_pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    geometry: str = "exact"

    @classmethod
    def scaled_on(cls, network: Network | None, number: int, pairs: np.ndarray | None,
                  x: np.ndarray, robot: ICub, segment_pairs: np.ndarray | None = None,
                  geometry: str = "exact") -> PointsNetwork:
        """With the scaling of the distances measured on features ``x`` (N, dim)."""
        return cls._scaled(network, number, pairs, x, robot, segment_pairs, geometry)[0]

    @classmethod
    def scaled_with_inputs(cls, network: Network | None, number: int,
                           pairs: np.ndarray | None, x: np.ndarray, robot: ICub,
                           segment_pairs: np.ndarray | None = None,
                           geometry: str = "exact") -> tuple[PointsNetwork, np.ndarray]:
        """:meth:`scaled_on` and its :meth:`inputs` at ``x``, from one pass of the
        distances (the forward kinematics of every record is training's costliest
        step before the epochs)."""
        net, x, d = cls._scaled(network, number, pairs, x, robot, segment_pairs, geometry)
        return net, net.inputs_of(x, d)

    @classmethod
    def _scaled(cls, network: Network | None, number: int, pairs: np.ndarray | None,
                x: np.ndarray, robot: ICub, segment_pairs: np.ndarray | None,
                geometry: str) -> tuple[PointsNetwork, np.ndarray, np.ndarray]:
        """The scaled network, x as float64 (N, dim) and its distances (N, D + S)."""
        unscaled = cls.unscaled(number, robot, pairs, segment_pairs, geometry)
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        d = unscaled.distances_of(x)
        return unscaled.scaled_by(d, network), x, d

    @classmethod
    def unscaled(cls, number: int, robot: ICub, pairs: np.ndarray | None = None,
                 segment_pairs: np.ndarray | None = None, geometry: str = "exact"
                 ) -> PointsNetwork:
        """No network and no scaling yet (``d_lo = 0``, ``d_hi = 1``): for the distances
        of records (:meth:`distances_of`), then :meth:`scaled_by` some of them."""
        points = PointDistances.of_submodel(robot, number, pairs, segment_pairs, geometry)
        return cls(None, number, points.pairs, np.zeros(len(points)),
                   np.ones(len(points)), robot, points.segment_pairs, geometry)

    def scaled_by(self, d: np.ndarray, network: Network | None = None) -> PointsNetwork:
        """This network's points, scaled on the distances ``d`` (N, D + S) metres of
        its training records."""
        lo, hi = d.min(axis=0), d.max(axis=0)
        if (hi - lo < 1e-6).any():
            raise ValueError("a point distance is constant over the records; drop its pair")
        return PointsNetwork(network, self.number, self.pairs, lo, hi, self.robot,
                             self.segment_pairs, self.geometry)

    def distances_of(self, x: np.ndarray) -> np.ndarray:
        """:meth:`distances` of many records (N, dim), in chunks: (N, D + S) metres."""
        return np.concatenate([self.distances(x[s:s + CHUNK])
                               for s in range(0, max(len(x), 1), CHUNK)])

    @cached_property
    def points(self) -> PointDistances:
        return PointDistances.of_submodel(self._robot, self.number, self.pairs,
                                          self.segment_pairs, self.geometry)

    @property
    def _robot(self) -> ICub:
        if self.robot is None:
            self.robot = ICub()
        return self.robot

    @property
    def dim(self) -> int:
        return submodel(self.number).dim

    @property
    def n_distances(self) -> int:
        return len(self.pairs) + len(self.segment_pairs)

    @property
    def n_parameters(self) -> int:
        return self.network.n_parameters + 2 * self.n_distances

    @property
    def widths(self) -> tuple[int, ...]:
        return self.network.widths

    def distances(self, x: np.ndarray) -> np.ndarray:
        """(N, D) metres at the postures of features x (N, dim)."""
        sm, robot = submodel(self.number), self._robot
        lo, hi = robot.lower[sm.features], robot.upper[sm.features]
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        q = np.zeros((len(x), robot.n_joints))
        q[:, sm.features] = lo + x * (hi - lo)
        return self.points.distances(robot, q)

    def inputs(self, x: np.ndarray) -> np.ndarray:
        """The network's inputs ``[x, scaled d]`` (N, dim + D), float32."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        out = np.empty((len(x), self.dim + self.n_distances), dtype=np.float32)
        for s in range(0, len(x), CHUNK):
            part = x[s:s + CHUNK]
            out[s:s + CHUNK] = self.inputs_of(part, self.distances(part))
        return out

    def inputs_of(self, x: np.ndarray, d: np.ndarray) -> np.ndarray:
        """``[x, scaled d]`` (N, dim + D), float32, for features x and their distances d."""
        out = np.empty((len(x), x.shape[1] + self.n_distances), dtype=np.float32)
        out[:, :x.shape[1]] = x
        out[:, x.shape[1]:] = (d - self.d_lo) / (self.d_hi - self.d_lo)
        return out

    def gamma(self, x: np.ndarray) -> np.ndarray:
        """Gamma (N,) of features (N, dim)."""
        return np.concatenate([self.network.gamma(self.inputs(x[s:s + CHUNK]))
                               for s in range(0, max(len(x), 1), CHUNK)])

    def arrays(self) -> dict[str, np.ndarray]:
        segments = ({"segment_pairs": self.segment_pairs.astype(np.int64)}
                    if len(self.segment_pairs) else {})
        return {**self.network.arrays(), "point_pairs": self.pairs.astype(np.int64),
                **segments, "distance_lo": self.d_lo, "distance_hi": self.d_hi}

    @classmethod
    def from_arrays(cls, arrays: dict, number: int, robot: ICub | None = None,
                    geometry: str = "exact") -> PointsNetwork:
        missing = {"point_pairs", "distance_lo", "distance_hi"} - set(arrays)
        if missing:
            raise ValueError(f"a points network needs the arrays {sorted(missing)}")
        network = Network.from_arrays({k: v for k, v in arrays.items()
                                       if k[0] in "Wb" and k[1:].isdigit()})
        pairs = np.asarray(arrays["point_pairs"], dtype=np.int64)
        segments = np.asarray(arrays.get("segment_pairs", np.zeros((0, 2))), dtype=np.int64)
        lo, hi = (np.asarray(arrays[k], dtype=np.float64) for k in ("distance_lo",
                                                                     "distance_hi"))
        d = len(pairs) + len(segments)
        if (pairs.shape != (len(pairs), 2) or segments.shape != (len(segments), 2) or
                lo.shape != (d,) or hi.shape != (d,) or (hi <= lo).any()):
            raise ValueError(f"point pairs {pairs.shape}, segment pairs {segments.shape} "
                             f"and distance ranges {lo.shape}, {hi.shape} do not match")
        if network.dim != submodel(number).dim + d:
            raise ValueError(f"the network has {network.dim} inputs, expected "
                             f"{submodel(number).dim} joints + {d} distances")
        return cls(network, number, pairs, lo, hi, robot, segments,
                   check_geometry(geometry))
