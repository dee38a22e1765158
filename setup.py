"""Build script for pc_robust_ros (ament_python and plain pip)."""

import re
from glob import glob
from pathlib import Path

from setuptools import setup

PACKAGE = 'pc_robust_ros'
HERE = Path(__file__).resolve().parent

# One version string, kept in package.xml.
VERSION = re.search(
    r'<version>([^<]+)</version>', (HERE / 'package.xml').read_text()
).group(1)

# Executables that `ros2 run pc_robust_ros <exe>` must find in lib/<package>/.
EXECUTABLES = {
    'synthesis_node': 'pc_robust_ros.nodes.executables:synthesis_node',
    'synthesis_lifecycle_node': 'pc_robust_ros.nodes.executables:synthesis_lifecycle_node',
    'f16_sim_node': 'pc_robust_ros.nodes.executables:f16_sim_node',
    'pc-robust': 'pc_robust_ros.cli:main',
}
# The ROS and file layers, lowest first (see test/test_architecture.py).
LAYERS = ['params', 'runs', 'analysis', 'sweep', 'report', 'nodes', 'cli']

setup(
    name=PACKAGE,
    version=VERSION,
    description='Polynomial-chaos robust state-feedback synthesis for ROS 2',
    license='Apache-2.0',
    python_requires='>=3.10',
    # `core/` is the numerics library; it installs as pc_robust_ros.core,
    # never as a top-level module named `core`.
    packages=[PACKAGE, f'{PACKAGE}.core', *(f'{PACKAGE}.{layer}' for layer in LAYERS)],
    package_dir={PACKAGE: PACKAGE, f'{PACKAGE}.core': 'core'},
    package_data={PACKAGE: ['py.typed'], f'{PACKAGE}.core': ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/launch', sorted(glob('launch/*_launch.py'))),
        (f'share/{PACKAGE}/config', sorted(glob('config/*.yaml'))),
        (f'lib/{PACKAGE}', [f'scripts/{name}' for name in EXECUTABLES]),
    ],
    install_requires=[
        'numpy>=1.26',
        'scipy>=1.11',
        'clarabel>=0.9',
        'cvxopt>=1.3',
        'PyYAML>=6.0',
        'mcap>=1.2',
        'mcap-ros2-support>=0.5',
        'matplotlib>=3.8',
    ],
    extras_require={
        'ros': ['ros-jazzy-rclpy[fastrtps]', 'ros-jazzy-common-interfaces'],
        'dask': ['dask[distributed]>=2024.1'],
        'test': ['pytest>=8', 'pytest-xdist>=3.5', 'ruff>=0.6', 'chaospy>=4.3', 'cvxpy>=1.5',
                 'rosbags>=0.10'],
    },
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in EXECUTABLES.items()],
    },
    zip_safe=False,
)
