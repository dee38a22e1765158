"""The seeded family of robot-sized models of ``bench_scale.py``.

A0 is random n x n (entries N(0, 1/n)) shifted to spectral abscissa -0.3; each of p
uniform parameters on [-1, 1] enters affinely, A0 + Σ d_i A_i with ||A_i||_2 = 0.15; B
is random n x m (m = max(1, n // 3)) and constant; Q = I, R = I. A *non-affine* member
adds 0.15 c_k (exp(0.3 d1) - 1) to each diagonal entry (c_k in [-1, 1]); a *discrete*
member is the continuous one held by zero-order hold over T = 0.1 s.
"""

from __future__ import annotations

import math

import numpy as np

#: Sample time of the discrete members.
SAMPLE_TIME = 0.1


def matrices(n: int, p: int, nonaffine: bool = False, seed: int = 0) -> dict:
    """Return A0, the A_i, B and the non-affine coefficients c of a family member."""
    rng = np.random.default_rng(1000 * n + 10 * p + seed)
    m = max(1, n // 3)
    A0 = rng.normal(size=(n, n)) / math.sqrt(n)
    A0 -= (np.linalg.eigvals(A0).real.max() + 0.3) * np.eye(n)
    As = []
    for _ in range(p):
        Ai = rng.normal(size=(n, n))
        As.append(0.15 * Ai / np.linalg.norm(Ai, 2))
    B = rng.normal(size=(n, m)) / math.sqrt(n)
    c = 0.15 * rng.uniform(-1.0, 1.0, n) if nonaffine else np.zeros(n)
    return {'A0': A0, 'A': As, 'B': B, 'c': c, 'nonaffine': nonaffine}


def a_of(raw: dict):
    """Return Δ ↦ A(Δ) of a member, in numpy (for the plain baseline)."""
    def A(x: np.ndarray) -> np.ndarray:
        out = raw['A0'] + sum(xi * Ai for xi, Ai in zip(x, raw['A'], strict=True))
        if raw['nonaffine']:
            out = out + np.diag(raw['c'] * (math.exp(0.3 * x[0]) - 1.0))
        return out
    return A


def model(n: int, p: int, kind: str = 'affine', seed: int = 0):
    """Return the package's model of a member (``kind``: affine, nonaffine or discrete)."""
    from pc_robust_ros.core import UncertainModel
    from pc_robust_ros.params import model_from_parameters

    raw = matrices(n, p, kind == 'nonaffine', seed)
    m = raw['B'].shape[1]
    dens = ['uniform(-1, 1)'] * p
    if kind != 'nonaffine':
        mdl = UncertainModel.from_arrays([raw['A0'], *raw['A']], [raw['B']], np.eye(n),
                                         np.eye(m), dens)
        return mdl.held(SAMPLE_TIME) if kind == 'discrete' else mdl
    names = [f'd{i + 1}' for i in range(p)]
    entries = []
    for i in range(n):
        for j in range(n):
            e = repr(float(raw['A0'][i, j])) + ''.join(
                f' + {float(Ak[i, j])!r}*{nm}' for Ak, nm in zip(raw['A'], names, strict=True))
            if i == j:
                e += f' + {float(raw["c"][i])!r}*(exp(0.3*d1) - 1)'
            entries.append(e)
    return model_from_parameters({
        'model.states': [f'x{i + 1}' for i in range(n)],
        'model.inputs': [f'u{i + 1}' for i in range(m)],
        'model.uncertainty.names': names, 'model.uncertainty.densities': dens,
        'model.A': entries, 'model.B': raw['B'].ravel().tolist(),
        'model.Q': np.eye(n).ravel().tolist(), 'model.R': np.eye(m).ravel().tolist()})
