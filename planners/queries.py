"""Hard joint-space queries for the planning benchmark, generated and committed.

A query is a start and a goal posture, both free by the exact :class:`MeshChecker`
(every checked pair of the planned submodels at least 1 cm apart) and by the learned
checker at its default margin, whose straight line collides: at least
``min_blocked`` of the postures along it (every 0.1 rad) are collided by the meshes
(candidates are screened first with the learned checker, which is 100x cheaper).
Start and goal are drawn uniformly over the preset's joints (others at "home"), so the
obstacles are what the robot's own body puts between them: arms passing through each
other or the chest (preset "arms"), the torso in the way ("upper_body"), legs and arms
crossing ("whole_body"). Regenerate with ``sca-gym plan-queries``.

*Near-contact* queries (:func:`generate_near_contact_queries`, ``sca-gym plan-queries
--near-contact``) are harder for a learned checker: start and goal each rest 1-3 cm from
the body by the meshes (an arm against the chest, a hand near the head or the other
hand), where Gamma is least reliable. Only the meshes judge them: the learned checker
may well call them collided.
"""

from __future__ import annotations

import json

import numpy as np
from tqdm import tqdm

from sca_gym.io import write_json
from sca_gym.mesh_checker import MeshChecker
from sca_gym.provenance import code_version

from .problem import JointSpaceProblem
from .validity import LearnedValidity, MeshValidity
from .verify import densify

DEFAULT_COUNTS = {"arms": 4, "upper_body": 2, "whole_body": 2}


def blocked_fraction(problem, validity, a: np.ndarray, b: np.ndarray,
                     resolution: float = 0.1) -> float:
    """Share of the postures every ``resolution`` rad on the segment a-b that
    ``validity`` (learned or mesh) calls in collision."""
    points, _ = densify(problem.full(np.array([a, b])), resolution)
    return float(np.mean([not validity.valid(problem.reduce(q)) for q in points]))


def generate_queries(robot, counts: dict[str, int] | None = None, seed: int = 0,
                     min_blocked: float = 0.1, checker: MeshChecker | None = None,
                     progress: bool = True) -> dict:
    """Queries per preset (see the module docs), as a JSON-ready dict."""
    counts = counts or DEFAULT_COUNTS
    checker = checker or MeshChecker(robot)
    rng = np.random.default_rng(seed)
    queries = []
    for preset, count in counts.items():
        problem = JointSpaceProblem(robot, preset)
        learned, mesh = LearnedValidity(problem), MeshValidity(problem, checker)
        found, tries = 0, 0
        bar = tqdm(total=count, desc=f"queries {preset}", disable=not progress, leave=False)
        while found < count:
            tries += 1
            a, b = (problem.lower + rng.random((2, problem.dim)) * (problem.upper
                                                                     - problem.lower))
            if not (learned.valid(a) and learned.valid(b) and mesh.valid(a)
                    and mesh.valid(b)):
                continue
            if blocked_fraction(problem, learned, a, b) < 0.5 * min_blocked:
                continue
            blocked = blocked_fraction(problem, mesh, a, b)
            if blocked < min_blocked:
                continue
            found += 1
            bar.update()
            queries.append({"name": f"{preset}-{found}", "preset": preset,
                            "start": problem.full(a).tolist(), "goal": problem.full(b).tolist(),
                            "straight_line_blocked": blocked, "draws": tries})
        bar.close()
    return {"robot_model": robot.model_name, "seed": seed, "min_blocked": min_blocked,
            "hold": "home", "learned_margin": learned.margin, "code_version": code_version(),
            "queries": queries}


def load_queries(path: str | None = None) -> dict:
    """The committed queries (default: shipped with the models) or a file."""
    if path is None:
        from importlib import resources

        path = str(resources.files("sca_gym.models") / "icub_v2_5" / "plan_queries.json")
    try:
        with open(path) as fh:
            data = json.load(fh)
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read planning queries from {path}: {exc}; generate them "
                         "with `sca-gym plan-queries --out FILE`") from exc
    return data


NEAR_CONTACT_COUNTS = {"arms": 6, "upper_body": 4}
NEAR_BAND = (0.01, 0.03)  #: m: the smallest mesh distance of a near-contact posture
#: the closest pair must hold one of these: a hand or forearm near the body (the upper
#: arms sit 2.7 cm from the chest at rest, so nearly every posture is "near" otherwise)
NEAR_LINKS = ("l_hand", "r_hand", "l_forearm", "r_forearm")


def _near_contact(problem, checker, rng, band, tries: int) -> tuple[np.ndarray, dict, int]:
    """A posture of the problem's joints whose closest pair over its submodels holds a
    hand or forearm and lies within ``band`` (m) by the meshes, by uniform draws."""
    submodels = problem.submodels()
    for draw in range(1, tries + 1):
        x = problem.lower + rng.random(problem.dim) * (problem.upper - problem.lower)
        d, pairs = checker.query(problem.full(x), submodels)
        k = int(np.argmin(d))
        if band[0] <= d[k] <= band[1] and set(pairs[k]) & set(NEAR_LINKS):
            return x, {"distance_m": float(d[k]), "pair": list(pairs[k])}, draw
    raise RuntimeError(f"no posture within {band} m found in {tries} draws")


def generate_near_contact_queries(robot, counts: dict[str, int] | None = None,
                                  seed: int = 0, band: tuple[float, float] = NEAR_BAND,
                                  checker: MeshChecker | None = None,
                                  progress: bool = True, tries: int = 20000) -> dict:
    """Queries whose start and goal each lie ``band`` (m) from the body by the meshes."""
    counts = counts or NEAR_CONTACT_COUNTS
    checker = checker or MeshChecker(robot)
    rng = np.random.default_rng(seed)
    queries = []
    for preset, count in counts.items():
        problem = JointSpaceProblem(robot, preset)
        for i in tqdm(range(count), desc=f"near-contact {preset}", disable=not progress,
                      leave=False):
            (a, da, na), (b, db, nb) = (_near_contact(problem, checker, rng, band, tries)
                                        for _ in range(2))
            queries.append({"name": f"near-{preset}-{i + 1}", "preset": preset,
                            "start": problem.full(a).tolist(),
                            "goal": problem.full(b).tolist(),
                            "start_closest": da, "goal_closest": db, "draws": na + nb})
    return {"robot_model": robot.model_name, "seed": seed, "near_contact_band_m": list(band),
            "hold": "home", "code_version": code_version(), "queries": queries}


def save_queries(data: dict, path: str) -> None:
    write_json(data, path)
