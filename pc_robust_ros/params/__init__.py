"""Parameters: the ROS parameter YAML of model files, the model keys, the settings tables.

One model description serves every entry point: the nodes (``--params-file``),
launch files, the ``pc-robust`` command line and the tests all read the same
files, with the same types and the same validation.
"""

from .model_params import MODEL_KEYS, load_model, model_from_parameters, model_parameters
from .ros_yaml import WILDCARD, ConfigError, read_parameters
from .settings import (
    SIM_SETTINGS,
    SYNTHESIS_SETTINGS,
    Setting,
    check_setting,
    design_arguments,
    resolve_settings,
)
from .share import PACKAGE, default_params_file

__all__ = [
    'ConfigError', 'WILDCARD', 'read_parameters', 'MODEL_KEYS', 'model_parameters',
    'model_from_parameters', 'load_model', 'PACKAGE', 'default_params_file', 'Setting',
    'SYNTHESIS_SETTINGS', 'SIM_SETTINGS', 'check_setting', 'resolve_settings',
    'design_arguments',
]
