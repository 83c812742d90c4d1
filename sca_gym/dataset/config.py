"""What a dataset is: its configuration, as one frozen, hashable record.

Two runs with the same :class:`DatasetConfig` produce the same records, whatever the
number of workers or the backend: chunk ``i`` is drawn from its own seed
``SeedSequence([seed, i])``. The configuration is stored in the dataset's manifest; a
folder holding a dataset with another configuration is never written to.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, fields

from ..labels import COLLIDED, NEAR
from ..robot import DEFAULT_MODEL
from ..submodels import submodel

#: Paper Section IV-A: 50 % collided, 35 % free but near, 15 % free (any distance).
RATIOS = (0.50, 0.35, 0.15)
BUCKETS = ("collided", "near", "free")
BALANCE = ("perturb", "none")
#: Default scale range of the noise around an anchor (normalised units): 1-10 % of each
#: joint's range, the balancing perturbations' own.
SPREAD = (0.01, 0.1)


@dataclass(frozen=True)
class DatasetConfig:
    """Configuration of one submodel's dataset.

    Attributes:
        submodel: 1..10 (paper Table I); only its joints are varied, every other joint
            stays at the zero posture (:meth:`ICub.zero`: 0 rad, elbows at 15 deg).
        size: number of records.
        seed: base seed; chunk ``i`` uses ``SeedSequence([seed, i])``.
        margin: collided threshold in metres (paper: 1 cm; 3 cm for margin models).
        near_band: width of the "free but near" band above ``margin`` (paper: 4 cm,
            so near is 1 to 5 cm).
        ratios: shares of the collided / near / free buckets, or None for a *uniform*
            dataset (every uniform sample kept, unbalanced, as a planner sees them).
        balance: "perturb" proposes Gaussian perturbations of postures already found
            below the near threshold when uniform sampling fills a bucket too slowly;
            "none" is plain rejection sampling.
        min_uniform_rate: a bucket is balanced by the heuristic when its measured
            uniform acceptance rate is below this.
        family: at most this many perturbed records descend from one uniform posture
            (see :mod:`sca_gym.dataset.sampler`).
        budget: at most ``budget * rows`` proposals per chunk; buckets still short then
            are reported, not looped on.
        chunk_size: records per chunk file.
        quantize: None, or bits per feature: proposals are snapped to a grid of
            ``2**bits`` cell centres (compact, exact test sets).
        robot: icub-models model name.
        geometry: the ground truth's collision geometry (:data:`sca_gym.geometry.
            GEOMETRIES`); left out of :meth:`to_dict` (and so of :attr:`key`) when
            "exact", so that datasets made before the choice existed keep their key.
        at_limits: share of the joints of each uniform proposal put at one of their
            limits (either, at random): the corners and faces of the joint box, where
            saturating policies and IK solutions rest and plain uniform sampling never
            goes. 0 (the default, left out of :meth:`to_dict` like "exact") is plain
            uniform sampling.
        around: None (uniform proposals), or the digest of the anchors the proposals
            are drawn around (:mod:`sca_gym.dataset.anchors`; the anchors are kept in
            the dataset folder). Left out of :meth:`to_dict` when None, with ``spread``.
        spread: (low, high) of the log-uniform scale of the Gaussian noise around an
            anchor, normalised units (a share of each joint's range).
    """

    submodel: int
    size: int
    seed: int = 0
    margin: float = COLLIDED
    near_band: float = NEAR - COLLIDED
    ratios: tuple[float, float, float] | None = RATIOS
    balance: str = "perturb"
    min_uniform_rate: float = 0.2
    family: int = 4
    budget: int = 50
    chunk_size: int = 2000
    quantize: int | None = None
    robot: str = DEFAULT_MODEL
    geometry: str = "exact"
    at_limits: float = 0.0
    around: str | None = None
    spread: tuple[float, float] = SPREAD

    def __post_init__(self) -> None:
        from ..geometry import check_geometry

        check_geometry(self.geometry)
        submodel(self.submodel)  # raises for unknown numbers
        if not isinstance(self.size, int) or self.size <= 0:
            raise ValueError(f"size must be a positive integer of records, got {self.size!r}")
        if not isinstance(self.chunk_size, int) or self.chunk_size <= 0:
            raise ValueError(f"chunk_size must be a positive integer, got {self.chunk_size!r}")
        if not (math.isfinite(self.margin) and self.margin > 0):
            raise ValueError(f"margin must be a positive distance in metres, got {self.margin}")
        if not (math.isfinite(self.near_band) and self.near_band > 0):
            raise ValueError(f"near_band must be positive (metres), got {self.near_band}")
        if self.ratios is not None:
            r = tuple(float(v) for v in self.ratios)
            if len(r) != 3 or min(r) < 0 or abs(sum(r) - 1) > 1e-9:
                raise ValueError(f"ratios must be three non-negative shares (collided, near, "
                                 f"free) summing to 1, got {self.ratios}")
            object.__setattr__(self, "ratios", r)
        if self.balance not in BALANCE:
            raise ValueError(f"balance must be one of {BALANCE}, got {self.balance!r}")
        if self.quantize is not None and not (isinstance(self.quantize, int)
                                              and 2 <= self.quantize <= 16):
            raise ValueError(f"quantize must be None or 2..16 bits, got {self.quantize!r}")
        if not isinstance(self.family, int) or self.family < 1:
            raise ValueError(f"family must be a positive integer, got {self.family!r}")
        if not (math.isfinite(self.at_limits) and 0.0 <= self.at_limits <= 1.0):
            raise ValueError(f"at_limits must be a share in [0, 1], got {self.at_limits!r}")
        if self.around is not None and not (isinstance(self.around, str) and self.around):
            raise ValueError(f"around must be None or an anchors digest, got {self.around!r}")
        spread = tuple(float(v) for v in self.spread)
        if len(spread) != 2 or not (0.0 < spread[0] <= spread[1] <= 1.0):
            raise ValueError(f"spread must be (low, high) with 0 < low <= high <= 1 "
                             f"(shares of each joint's range), got {self.spread!r}")
        object.__setattr__(self, "spread", spread)
        if self.budget < 1:
            raise ValueError(f"budget must be >= 1 proposal per record, got {self.budget}")

    @property
    def near(self) -> float:
        """Upper end of the near band (m)."""
        return self.margin + self.near_band

    @property
    def uniform(self) -> bool:
        return self.ratios is None

    @property
    def n_chunks(self) -> int:
        return -(-self.size // self.chunk_size)

    def chunk_rows(self, index: int) -> int:
        """Records in chunk ``index`` (the last one may be smaller)."""
        return min(self.chunk_size, self.size - index * self.chunk_size)

    def quotas(self, rows: int) -> tuple[int, int, int]:
        """Records per bucket in a chunk of ``rows`` (largest remainder rounding)."""
        if self.ratios is None:
            return (0, 0, rows)
        raw = [r * rows for r in self.ratios]
        q = [math.floor(v) for v in raw]
        for i in sorted(range(3), key=lambda i: q[i] - raw[i])[: rows - sum(q)]:
            q[i] += 1
        return tuple(q)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["ratios"] = list(self.ratios) if self.ratios is not None else None
        if d["geometry"] == "exact":
            del d["geometry"]
        if d["at_limits"] == 0.0:
            del d["at_limits"]
        if d["around"] is None:
            del d["around"], d["spread"]
        else:
            d["spread"] = list(self.spread)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> DatasetConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown dataset configuration keys {sorted(unknown)}")
        d = dict(d)
        if d.get("ratios") is not None:
            d["ratios"] = tuple(d["ratios"])
        if "spread" in d:
            d["spread"] = tuple(d["spread"])
        return cls(**d)

    @property
    def key(self) -> str:
        """Short hash of the configuration, stamped into every chunk."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def differences(self, other: DatasetConfig) -> list[str]:
        """Human-readable ``field: ours != theirs`` for every differing field."""
        a, b = asdict(self), asdict(other)
        return [f"{k}: {b[k]!r} != {a[k]!r}" for k in a if a[k] != b[k]]
