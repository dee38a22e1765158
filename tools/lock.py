"""Write constraints.txt: the exact versions of a venv in which `make test` passed.

Usage (what `make lock` runs)::

    python tools/lock.py VENV_PYTHON > constraints.txt

It lists every distribution that pip installed into the venv from the package index
(``pip inspect``), pinned with ``==``. Left out are this package itself and the
``*.egg-info`` entries that the ROS 2 wheels carry inside themselves (``rclpy``,
``std_msgs``, ...): they are not index distributions, so pip could not resolve them.
"""

from __future__ import annotations

import json
import subprocess
import sys

HEADER = """\
# The versions `make test` passed with: pip installs with `-c constraints.txt`.
# Refresh with `make lock` (a fresh venv with the newest releases, the whole suite,
# then this file from that venv); see docs/install.md.
"""


def main(python: str) -> int:
    """Print the constraints of the venv whose interpreter is ``python``."""
    report = json.loads(subprocess.run(
        [python, '-m', 'pip', 'inspect', '--disable-pip-version-check'],
        check=True, capture_output=True, text=True).stdout)
    pins = []
    for dist in report['installed']:
        meta = dist['metadata']
        name = meta['name']
        if dist['metadata_location'].endswith('.egg-info') or \
                name.replace('_', '-').lower() == 'pc-robust-ros':
            continue
        pins.append(f"{name}=={meta['version']}")
    sys.stdout.write(HEADER + ''.join(f'{p}\n' for p in sorted(pins, key=str.lower)))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else sys.executable))
