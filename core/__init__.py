"""Numerics of polynomial-chaos EMS synthesis; usable without ROS.

Import as ``pc_robust_ros.core``. The main entry points:

- :func:`~pc_robust_ros.core.config.load_model` reads a model file;
- :func:`~pc_robust_ros.core.pc.generate_expansion` builds an orthonormal basis;
- :func:`~pc_robust_ros.core.galerkin.galerkin` projects a model onto it.
"""

from .config import ConfigError, default_params_file, load_model, model_from_parameters
from .densities import Beta, Density, Gamma, Normal, Tabulated, TruncatedNormal, Uniform
from .galerkin import GalerkinModel, galerkin
from .model import UncertainModel
from .pc import PolynomialChaos, gauss_rule, generate_expansion

__all__ = [
    'ConfigError', 'default_params_file', 'load_model', 'model_from_parameters',
    'Beta', 'Density', 'Gamma', 'Normal', 'Tabulated', 'TruncatedNormal', 'Uniform',
    'GalerkinModel', 'galerkin', 'UncertainModel',
    'PolynomialChaos', 'gauss_rule', 'generate_expansion',
]
