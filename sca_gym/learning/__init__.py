"""Learning boundary functions Gamma (paper Section IV): networks, metrics, model cards.

>>> from sca_gym.learning import train_model, evaluate_model, load_model
>>> model = train_model("data/train/sm01", out="models/icub_v2_5/nn-1cm")
>>> evaluate_model(model, "models/icub_v2_5/testsets/sm01-uniform.npz")["false_free_rate"]
"""

from .evaluate import evaluate_boundary, evaluate_model, gamma_margin_rates
from .metrics import confusion
from .model import BoundaryModel, check_card, load_model, model_files
from .network import HIDDEN, Network
from .train import TrainConfig, train_model, train_network

__all__ = ["HIDDEN", "BoundaryModel", "Network", "TrainConfig", "check_card", "confusion",
           "evaluate_boundary", "evaluate_model", "gamma_margin_rates", "load_model",
           "model_files", "train_model", "train_network"]
