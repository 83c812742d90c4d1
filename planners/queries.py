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


def save_queries(data: dict, path: str) -> None:
    write_json(data, path)
