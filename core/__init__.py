"""The mathematics of polynomial-chaos EMS synthesis: no ROS, no files, no plots.

Import as ``pc_robust_ros.core``. It takes and returns numpy arrays and small
frozen dataclasses, and never imports rclpy, message packages, yaml, matplotlib,
mcap or dask (a test checks it). The main entry points:

- :class:`UncertainModel` (``from_arrays`` for affine models given as matrices);
- :func:`pc_lqr`, :func:`mc_lqr`, :func:`worst_case_lqr`: Theorem 3, u = K x;
- :func:`ems_decay_rate` (:func:`analyze`): Theorem 1 for a given gain;
- :func:`pc_dlqr`, :func:`mc_dlqr`, :func:`worst_case_dlqr`, :func:`ems_decay_factor`:
  the same in discrete time, for a controller sampled every T seconds;
- :func:`coverage_lqr`, :func:`coverage_dlqr`: the best gain certified on a box of
  given probability; :func:`certify`: the largest boxes a given gain is certified on;
- :func:`synthesize`: the general entry point (Theorems 2 and 3, every option), and
  :func:`design`, which also takes a coverage;
- :func:`generate_expansion` and :func:`galerkin`: PC bases and projections.

Model files (ROS parameter YAML) are read by :func:`pc_robust_ros.params.load_model`.
"""

from .certify import Certification, certify
from .decay import analyze
from .densities import Beta, Density, Gamma, Normal, Tabulated, TruncatedNormal, Uniform
from .design import design
from .errors import ArgumentError, DesignError, ModelError, PcRobustError, SynthesisError
from .galerkin import GalerkinModel, galerkin
from .lqr import (
    coverage_dlqr,
    coverage_lqr,
    ems_decay_factor,
    ems_decay_rate,
    mc_dlqr,
    mc_lqr,
    pc_dlqr,
    pc_lqr,
    worst_case_dlqr,
    worst_case_lqr,
)
from .model import UncertainModel
from .names import Formulation, Method, Objective, Status, Truncation
from .pc import PolynomialChaos, gauss_rule, generate_expansion
from .result import SynthesisResult
from .synthesis import check_design, synthesize

__all__ = [
    'Beta', 'Density', 'Gamma', 'Normal', 'Tabulated', 'TruncatedNormal', 'Uniform',
    'PcRobustError', 'ArgumentError', 'ModelError', 'DesignError', 'SynthesisError',
    'Method', 'Objective', 'Status', 'Formulation', 'Truncation',
    'GalerkinModel', 'galerkin', 'UncertainModel',
    'PolynomialChaos', 'gauss_rule', 'generate_expansion',
    'SynthesisResult', 'analyze', 'synthesize', 'check_design',
    'pc_lqr', 'mc_lqr', 'worst_case_lqr', 'ems_decay_rate',
    'pc_dlqr', 'mc_dlqr', 'worst_case_dlqr', 'ems_decay_factor',
    'coverage_lqr', 'coverage_dlqr', 'certify', 'Certification', 'design',
]
