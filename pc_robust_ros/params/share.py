"""Where the installed package keeps its files: the F-16 model and the node settings."""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

from .ros_yaml import ConfigError

__all__ = ['PACKAGE', 'MODEL_FILE', 'SETTINGS_FILE', 'package_config', 'default_params_file',
           'default_settings_file']

PACKAGE = 'pc_robust_ros'
#: The embedded model of every command (the paper's F-16), and the nodes' settings.
MODEL_FILE = 'f16.yaml'
SETTINGS_FILE = 'nodes.yaml'


def package_config(name: str) -> Path:
    """Return the installed ``share/pc_robust_ros/config/<name>``.

    Raises
    ------
    ConfigError
        If the package's share directory cannot be found.
    """
    rel = f'share/{PACKAGE}/config/{name}'
    candidates: list[Path] = []
    try:
        dist = metadata.distribution(PACKAGE)
        for f in dist.files or []:
            if str(f).replace('\\', '/').endswith(rel):
                candidates.append(Path(str(dist.locate_file(f))))
    except metadata.PackageNotFoundError:
        pass
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(PACKAGE)) / 'config' / name)
    except Exception:  # noqa: BLE001, S110 - ament index absent or not configured
        pass
    candidates.append(Path(__file__).resolve().parents[2] / 'config' / name)
    for c in candidates:
        if c.is_file():
            return c.resolve()
    raise ConfigError(f'cannot find the package file {rel}; pass --params FILE')


def default_params_file() -> Path:
    """Return the installed ``config/f16.yaml``, the embedded model of every command."""
    return package_config(MODEL_FILE)


def default_settings_file() -> Path:
    """Return the installed ``config/nodes.yaml``: the settings of the package's nodes."""
    return package_config(SETTINGS_FILE)
