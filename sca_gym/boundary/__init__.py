"""Fast whole-body evaluation of the learned boundary functions Gamma.

>>> from sca_gym import Boundary
>>> boundary = Boundary.load()               # models/icub_v2_5/nn-1cm
>>> gamma, grad = boundary.gamma_and_grad(q)  # (10,), (10, 29)
"""

from .boundary import BACKENDS, Boundary, models_folder
from .fused import FusedWeights, feature_map

__all__ = ["BACKENDS", "Boundary", "FusedWeights", "feature_map", "models_folder"]
