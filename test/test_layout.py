"""The installed layout that `ros2 run` and `ros2 launch` rely on on a full ROS install."""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

PACKAGE = 'pc_robust_ros'
PREFIX = Path(sys.prefix)
EXECUTABLES = ['synthesis_node', 'synthesis_lifecycle_node', 'f16_sim_node', 'pc-robust']


def test_package_is_found_through_the_ament_index():
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    env = {**os.environ, 'AMENT_PREFIX_PATH': str(PREFIX)}
    os.environ.update(env)
    share = Path(get_package_share_directory(PACKAGE))
    assert share == PREFIX / 'share' / PACKAGE
    assert Path(get_package_prefix(PACKAGE)) == PREFIX
    assert (PREFIX / 'share/ament_index/resource_index/packages' / PACKAGE).is_file()
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'f16.yaml').is_file()
    launch = sorted(p.name for p in (share / 'launch').glob('*_launch.py'))
    repo_launch = sorted(p.name for p in (Path(__file__).parents[1] / 'launch').glob('*_launch.py'))
    assert launch == repo_launch


def test_executables_in_lib_and_bin():
    for exe in EXECUTABLES:
        for d in (PREFIX / 'lib' / PACKAGE, PREFIX / 'bin'):
            p = d / exe
            assert p.is_file() and os.access(p, os.X_OK), p
    # `ros2 run` executes the lib/ file; it must work from any working directory.
    r = subprocess.run([str(PREFIX / 'lib' / PACKAGE / 'pc-robust'), '--version'],
                       capture_output=True, text=True, cwd=Path(__file__).parents[1], check=True)
    assert r.stdout.startswith('pc-robust ')


def test_core_is_not_a_top_level_module():
    assert importlib.util.find_spec('core') is None
    import pc_robust_ros.core

    assert Path(pc_robust_ros.core.__file__).parent.name == 'core'
    assert 'site-packages' in pc_robust_ros.core.__file__  # the install, not the source tree


def test_versions_agree():
    import re

    import pc_robust_ros

    xml = (PREFIX / 'share' / PACKAGE / 'package.xml').read_text()
    assert re.search(r'<version>([^<]+)</version>', xml).group(1) == pc_robust_ros.__version__


def test_core_never_imports_rclpy():
    code = ('import sys, pc_robust_ros.core, pc_robust_ros.core.lqr, '
            'pc_robust_ros.core.galerkin; print("rclpy" in sys.modules)')
    r = subprocess.run([sys.executable, '-P', '-c', code], capture_output=True, text=True,
                       check=True)
    assert r.stdout.strip() == 'False'
