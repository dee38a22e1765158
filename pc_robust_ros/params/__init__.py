"""Parameters: the ROS parameter YAML of model files, the model keys, the settings tables.

One model description serves every entry point: the nodes (``--params-file``),
launch files, the ``pc-robust`` command line and the tests all read the same
files, with the same types and the same validation.
"""

from .model_params import (
    MODEL_KEYS,
    ModelCache,
    load_model,
    model_from_parameters,
    model_parameters,
    parameters_of,
    read_model_file,
    resolved_model,
)
from .ros_yaml import (
    ROS_OWN,
    WILDCARD,
    ConfigError,
    check_not_dropped,
    command_line_sections,
    is_ros_own,
    read_parameters,
    read_sections,
)
from .settings import (
    MAX_STEPS,
    MODEL_FILE_SETTING,
    NODE_ONLY,
    SIM_SETTINGS,
    SYNTHESIS_SETTINGS,
    Setting,
    check_setting,
    check_sim_settings,
    check_synthesis_settings,
    design_arguments,
    resolve_settings,
)
from .share import PACKAGE, default_params_file, default_settings_file, package_config

__all__ = [
    'ConfigError', 'WILDCARD', 'ROS_OWN', 'is_ros_own', 'read_parameters', 'read_sections',
    'check_not_dropped', 'command_line_sections',
    'MODEL_KEYS', 'model_parameters', 'parameters_of', 'model_from_parameters', 'read_model_file',
    'resolved_model', 'load_model', 'ModelCache', 'PACKAGE', 'default_params_file',
    'default_settings_file', 'package_config', 'Setting', 'MODEL_FILE_SETTING', 'NODE_ONLY',
    'SYNTHESIS_SETTINGS', 'SIM_SETTINGS', 'MAX_STEPS', 'check_setting', 'resolve_settings',
    'design_arguments', 'check_synthesis_settings', 'check_sim_settings',
]
