"""Numerics of polynomial-chaos EMS synthesis; usable without ROS.

Import as ``pc_robust_ros.core``. The main entry points:

- :func:`~pc_robust_ros.core.config.load_model` reads a model file;
- :func:`~pc_robust_ros.core.pc.generate_expansion` builds an orthonormal basis;
- :func:`~pc_robust_ros.core.galerkin.galerkin` projects a model onto it;
- :func:`~pc_robust_ros.core.synthesis.synthesize` designs a gain (Theorems 2, 3,
  Monte Carlo, worst case) and :func:`~pc_robust_ros.core.synthesis.analyze`
  certifies one (Theorem 1).
"""

from .config import ConfigError, default_params_file, load_model, model_from_parameters
from .densities import Beta, Density, Gamma, Normal, Tabulated, TruncatedNormal, Uniform
from .galerkin import GalerkinModel, galerkin
from .model import UncertainModel
from .pc import PolynomialChaos, gauss_rule, generate_expansion
from .result import SynthesisResult
from .synthesis import SynthesisError, analyze, synthesize

__all__ = [
    'ConfigError', 'default_params_file', 'load_model', 'model_from_parameters',
    'Beta', 'Density', 'Gamma', 'Normal', 'Tabulated', 'TruncatedNormal', 'Uniform',
    'GalerkinModel', 'galerkin', 'UncertainModel',
    'PolynomialChaos', 'gauss_rule', 'generate_expansion',
    'SynthesisResult', 'SynthesisError', 'analyze', 'synthesize',
]
