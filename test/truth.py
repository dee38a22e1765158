"""Independent references for the tests: the values of test/data/references.yaml, closed forms.

``test/data/references.yaml`` is written by ``test/data/make_references.py``, which
does not import pc_robust_ros; every entry says how it was obtained.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import yaml


@cache
def references() -> dict:
    """Return the reference values (each group with its ``how``)."""
    return yaml.safe_load((Path(__file__).parent / 'data' / 'references.yaml').read_text())


def f16_pc(order: int) -> tuple[float, float]:
    """Return tr Y* and ||P*|| of the F-16 Theorem 3 PC design of an order."""
    e = references()['f16']['theorem3_pc']['orders'][order]
    return e['trace_y'], e['p_norm']


def jacobi_matrix(density, n):
    """The n x n Jacobi matrix of a density's orthonormal polynomials, from its recurrence."""
    alpha, beta = density.recurrence(n)
    off = np.sqrt(beta[1:n])
    return np.diag(alpha) + np.diag(off, 1) + np.diag(off, -1)
