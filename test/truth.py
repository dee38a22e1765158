"""Independent references for the tests: reference values from test/data, closed forms."""

from __future__ import annotations

import numpy as np


def jacobi_matrix(density, n):
    """The n x n Jacobi matrix of a density's orthonormal polynomials, from its recurrence."""
    alpha, beta = density.recurrence(n)
    off = np.sqrt(beta[1:n])
    return np.diag(alpha) + np.diag(off, 1) + np.diag(off, -1)
