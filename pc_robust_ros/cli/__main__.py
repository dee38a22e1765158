"""``python -m pc_robust_ros.cli``: the ``pc-robust`` command line."""

import sys

from .main import main

sys.exit(main())
