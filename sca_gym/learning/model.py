"""A learned boundary model of one submodel: arrays (npz) plus a model card (JSON).

``<dir>/smNN.npz`` holds the weights (no pickles), ``<dir>/smNN.json`` the card: what
the model is (method, submodel, feature joints, thresholds), what it is for (robot
model name, URDF/mesh hash, the robot's joint order), where it came from (dataset
manifest and content hash, training command, code version) and how good it is
(metrics on held-out sets). Loading checks the card against the robot and refuses a
model made for another robot, mesh set or joint order, saying what differs.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from ..io import write_json, write_npz
from ..robot import ICub
from ..submodels import submodel
from .kernel import RBFExpansion
from .network import Network

FORMAT = "sca-gym-model/1"
METHODS = {"nn": Network, "svm": RBFExpansion, "sparse-svm": RBFExpansion}


def model_files(folder: str, number: int) -> tuple[str, str]:
    """(weights .npz, card .json) of submodel ``number`` in ``folder``."""
    stem = os.path.join(folder, f"sm{number:02d}")
    return stem + ".npz", stem + ".json"


@dataclass
class BoundaryModel:
    """A trained boundary function Gamma of one submodel, with its card.

    ``network`` is a :class:`Network` (method "nn") or an :class:`RBFExpansion`
    ("svm", "sparse-svm"); both map normalised features (N, dim) to Gamma (N,)."""

    network: Network | RBFExpansion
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

    def gamma(self, x: np.ndarray) -> np.ndarray:
        """Gamma (N,) of normalised features (N, dim)."""
        return self.network.gamma(x)

    def save(self, folder: str) -> tuple[str, str]:
        """Write weights and card atomically; returns their paths."""
        os.makedirs(folder, exist_ok=True)
        npz, card = model_files(folder, self.submodel)
        write_npz(npz, **self.network.arrays())
        write_json(self.card, card)
        return npz, card


def make_card(robot: ICub, number: int, margin: float, near: float, method: str,
              network: Network | RBFExpansion) -> dict:
    """The identity part of a model card; training and metrics are added later."""
    sm = submodel(number)
    if method == "nn":
        architecture = {"widths": list(network.widths), "activation": "tanh",
                        "gamma": "z_free - z_collided (positive = free)",
                        "input": "x = (q - lower) / (upper - lower), radians"}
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
    if card.get("format") != FORMAT:
        raise ValueError(f"{path}: not an sca-gym model card (format {card.get('format')!r},"
                         f" expected {FORMAT!r})")
    made = card["robot"]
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
    try:
        with open(card_path) as fh:
            card = json.load(fh)
        if card.get("method") not in METHODS:
            raise ValueError(f"unknown method {card.get('method')!r} in the card")
        with np.load(npz, allow_pickle=False) as arrays:
            network = METHODS[card["method"]].from_arrays(dict(arrays))
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read the model of submodel {number} in {folder}: "
                         f"{exc}") from exc
    check_card(card, robot, card_path)
    if card["submodel"] != number:
        raise ValueError(f"{card_path} describes submodel {card['submodel']}, not {number}")
    if network.dim != submodel(number).dim:
        raise ValueError(f"{npz}: {network.dim} inputs, submodel {number} has "
                         f"{submodel(number).dim} features")
    return BoundaryModel(network, card)
