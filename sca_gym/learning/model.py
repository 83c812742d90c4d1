"""A learned boundary model of one submodel: arrays (npz) plus a model card (JSON).

``<dir>/smNN.npz`` holds the weights (no pickles), ``<dir>/smNN.json`` the card: what
the model is (method, submodel, feature joints, thresholds), what it is for (robot
model name, URDF/mesh hash, the robot's joint order), where it came from (dataset
manifest and content hash, training command, code version) and how good it is
(metrics on held-out sets), and the SHA-256 of the weights (``weights_sha256``).
Loading checks the card against the robot and refuses a model made for another robot,
mesh set or joint order, weights that are not the card's own (a file copied over
another) and weights that are not finite, saying what differs.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field

import numpy as np

from ..io import read_json, read_npz, write_json, write_npz
from ..robot import ICub
from ..submodels import submodel
from .kernel import RBFExpansion
from .network import Network
from .points_network import PointsNetwork

FORMAT = "sca-gym-model/1"
METHODS = {"nn": Network, "nn-points": PointsNetwork, "svm": RBFExpansion,
           "sparse-svm": RBFExpansion}
#: the methods Boundary fuses
NETWORKS = ("nn", "nn-points")


def weights_hash(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 over a model's arrays: names, dtypes, shapes and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def model_files(folder: str, number: int) -> tuple[str, str]:
    """(weights .npz, card .json) of submodel ``number`` in ``folder``."""
    stem = os.path.join(folder, f"sm{number:02d}")
    return stem + ".npz", stem + ".json"


@dataclass
class BoundaryModel:
    """A trained boundary function Gamma of one submodel, with its card.

    ``network`` is a :class:`Network` (method "nn") or an :class:`RBFExpansion`
    ("svm", "sparse-svm"); both map normalised features (N, dim) to Gamma (N,)."""

    network: Network | PointsNetwork | RBFExpansion
    card: dict = field(default_factory=dict)

    @property
    def method(self) -> str:
        return self.card["method"]

    @property
    def submodel(self) -> int:
        return int(self.card["submodel"])

    @property
    def margin(self) -> float:
        return float(self.card["thresholds_m"]["collided"])

    @property
    def geometry(self) -> str:
        """Collision geometry of the ground truth the model learned (cards written
        before the geometry was recorded learned the exact meshes)."""
        return card_geometry(self.card)

    def gamma(self, x: np.ndarray) -> np.ndarray:
        """Gamma (N,) of normalised features (N, dim)."""
        return self.network.gamma(x)

    def save(self, folder: str) -> tuple[str, str]:
        """Write weights and card (with the weights' hash) atomically; returns their
        paths."""
        os.makedirs(folder, exist_ok=True)
        npz, card = model_files(folder, self.submodel)
        arrays = self.network.arrays()
        self.card["weights_sha256"] = weights_hash(arrays)
        write_npz(npz, **arrays)
        write_json(self.card, card)
        return npz, card


def card_geometry(card: dict) -> str:
    """The ground-truth geometry a model card records ("exact" when it records none)."""
    return card.get("ground_truth", {}).get("geometry", "exact")


def make_card(robot: ICub, number: int, margin: float, near: float, method: str,
              network: Network | PointsNetwork | RBFExpansion) -> dict:
    """The identity part of a model card; training and metrics are added later."""
    sm = submodel(number)
    if method in NETWORKS:
        architecture = {"widths": list(network.widths), "activation": "tanh",
                        "gamma": "z_free - z_collided (positive = free)",
                        "input": "x = (q - lower) / (upper - lower), radians"}
        if method == "nn-points":
            architecture["input"] += (", then (d - distance_lo) / (distance_hi - "
                                      "distance_lo) of the point distances d in metres")
            architecture["point_pairs"] = network.points.names
            if network.geometry != "exact":  # cards before it was recorded: exact
                architecture["points_geometry"] = network.geometry
    else:
        architecture = {"kind": "RBF expansion sum_i a_i exp(-g |x - c_i|^2) + b",
                        "centres": len(network.coef), "g": network.gamma_rbf,
                        "input": "x = (q - lower) / (upper - lower), radians"}
    return {
        "format": FORMAT,
        "method": method,
        "submodel": number,
        "mirror_partners": [s for s in range(1, 11) if submodel(s).mirror_of == number],
        "features": list(sm.joints),
        "architecture": architecture,
        "n_parameters": network.n_parameters,
        "thresholds_m": {"collided": margin, "near": near},
        "robot": {"model": robot.model_name, "hash": robot.model_hash,
                  "joint_order": list(robot.joint_names)},
    }


def check_card(card: dict, robot: ICub, path: str = "model") -> None:
    """Refuse a model made for another robot, mesh set, joint order or submodel."""
    if not isinstance(card, dict) or card.get("format") != FORMAT:
        found = card.get("format") if isinstance(card, dict) else type(card).__name__
        raise ValueError(f"{path}: not an sca-gym model card (format {found!r}, expected "
                         f"{FORMAT!r})")
    missing = [k for k in ("method", "submodel", "features", "robot", "thresholds_m")
               if k not in card]
    made = card.get("robot")
    if not missing and isinstance(made, dict):
        missing = [f"robot.{k}" for k in ("model", "hash", "joint_order") if k not in made]
    if missing or not isinstance(made, dict):
        raise ValueError(f"{path}: the model card lacks {missing or ['robot']}; it is "
                         "incomplete: restore it or retrain the model with sca-gym train")
    if made["model"] != robot.model_name:
        raise ValueError(f"{path} was trained for the robot model {made['model']!r}, not "
                         f"{robot.model_name!r}; train one for this robot with sca-gym train")
    if made["hash"] != robot.model_hash:
        raise ValueError(f"{path} was trained on other URDF/mesh files of {made['model']} "
                         f"(hash {made['hash'][:12]} != {robot.model_hash[:12]}, another "
                         f"icub-models version?); retrain it on data of this model")
    if list(made["joint_order"]) != list(robot.joint_names):
        diff = [f"{i}: {a} != {b}" for i, (a, b) in
                enumerate(zip(made["joint_order"], robot.joint_names, strict=False)) if a != b]
        raise ValueError(f"{path} uses another joint order ({len(made['joint_order'])} vs "
                         f"{robot.n_joints} joints; first differences: {diff[:3]})")
    sm = submodel(card["submodel"])
    if list(card["features"]) != list(sm.joints):
        raise ValueError(f"{path}: its features {card['features']} are not those of "
                         f"submodel {sm.number} {list(sm.joints)}")


def load_model(folder: str, number: int, robot: ICub | None = None) -> BoundaryModel:
    """Load submodel ``number`` from ``folder``, checked against ``robot``."""
    robot = robot or ICub()
    npz, card_path = model_files(folder, number)
    for p in (npz, card_path):
        if not os.path.exists(p):
            raise ValueError(f"no model for submodel {number} in {folder} ({p} missing)")
    card = read_json(card_path, "restore the card or retrain the model with sca-gym train")
    check_card(card, robot, card_path)
    if card["method"] not in METHODS:
        raise ValueError(f"{card_path}: unknown method {card['method']!r}; one of "
                         f"{sorted(METHODS)}")
    try:
        arrays = read_npz(npz)
    except ValueError as exc:
        raise ValueError(f"{npz}: {exc}; restore the file or retrain the model") from exc
    expected = card.get("weights_sha256")
    if expected is None:
        raise ValueError(f"{card_path} holds no weights_sha256, so the weights cannot be "
                         "checked; retrain the model, or run `sca-gym stamp-weights "
                         f"{folder}` once you know the weights are this card's own")
    if weights_hash(arrays) != expected:
        raise ValueError(f"{npz} is not the weights its card {card_path} describes (SHA-256 "
                         f"differs: another model's file copied over it?); restore it or "
                         "retrain the model")
    try:
        network = (PointsNetwork.from_arrays(
                       arrays, number, robot,
                       card["architecture"].get("points_geometry", "exact"))
                   if card["method"] == "nn-points" else
                   METHODS[card["method"]].from_arrays(arrays))
    except (ValueError, KeyError) as exc:
        raise ValueError(f"cannot read the model of submodel {number} in {folder}: "
                         f"{exc}") from exc
    bad = [k for k, a in arrays.items() if a.dtype.kind == "f" and not np.isfinite(a).all()]
    if bad:
        raise ValueError(f"{npz}: weights {bad} hold NaN or inf; the model is unusable "
                         "(a diverged training?); retrain it")
    if card["submodel"] != number:
        raise ValueError(f"{card_path} describes submodel {card['submodel']}, not {number}")
    if network.dim != submodel(number).dim:
        raise ValueError(f"{npz}: {network.dim} inputs, submodel {number} has "
                         f"{submodel(number).dim} features")
    return BoundaryModel(network, card)


def stamp_weights(folder: str) -> list[str]:
    """Add ``weights_sha256`` to every model card in ``folder`` that lacks one (cards
    written before the hash existed); returns the cards changed. Run it only on
    weights known to be the cards' own: the hash vouches for them from then on."""
    changed = []
    for number in range(1, 11):
        npz, card_path = model_files(folder, number)
        if not (os.path.exists(npz) and os.path.exists(card_path)):
            continue
        card = read_json(card_path, "restore the card")
        if "weights_sha256" in card:
            continue
        card["weights_sha256"] = weights_hash(read_npz(npz))
        write_json(card, card_path)
        changed.append(card_path)
    return changed
