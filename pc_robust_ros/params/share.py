"""Where the installed package keeps its files: the share directory and the F-16 model."""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

from .ros_yaml import ConfigError

__all__ = ['PACKAGE', 'default_params_file']

PACKAGE = 'pc_robust_ros'


def default_params_file() -> Path:
    """Return the installed ``config/f16.yaml``, the embedded default of every command.

    Raises
    ------
    ConfigError
        If the package's share directory cannot be found.
    """
    rel = f'share/{PACKAGE}/config/f16.yaml'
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

        candidates.append(Path(get_package_share_directory(PACKAGE)) / 'config' / 'f16.yaml')
    except Exception:  # noqa: BLE001, S110 - ament index absent or not configured
        pass
    candidates.append(Path(__file__).resolve().parents[2] / 'config' / 'f16.yaml')
    for c in candidates:
        if c.is_file():
            return c.resolve()
    raise ConfigError(f'cannot find the default model file {rel}; pass --params FILE')
