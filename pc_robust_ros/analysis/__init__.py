"""Analysis of logged runs: each design's stability, E‖x‖² against its certificate, cost.

Reads runs through :mod:`pc_robust_ros.runs` and recomputes everything from the
logged draws, states and gains with :mod:`pc_robust_ros.core`; no ROS, no plots.
"""

from .comparison import Comparison, DesignResult, analyze_run, compare, design_label
from .metrics import DEFAULT_TAIL, fit_decay_rate, quantile
from .run_data import CompareError, RunData, read_run

__all__ = ['CompareError', 'RunData', 'read_run', 'Comparison', 'DesignResult', 'analyze_run',
           'compare', 'design_label', 'DEFAULT_TAIL', 'fit_decay_rate', 'quantile']
