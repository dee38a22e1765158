"""Small models for tests, built through the same flat parameters as a model file."""

import numpy as np

from pc_robust_ros.params import model_from_parameters


def flat_model(A, B, Q, R, names=('d',), densities=('uniform(-1, 1)',)):
    """Return a model from row-major lists (entries may be expression strings)."""
    A = np.asarray(A, dtype=object)
    B = np.asarray(B, dtype=float)
    n, m = B.shape
    return model_from_parameters({
        'model.states': [f'x{i}' for i in range(n)],
        'model.inputs': [f'u{i}' for i in range(m)],
        'model.uncertainty.names': list(names),
        'model.uncertainty.densities': list(densities),
        'model.A': [str(a) for a in A.ravel()],
        'model.B': B.ravel().tolist(),
        'model.Q': np.asarray(Q, dtype=float).ravel().tolist(),
        'model.R': np.asarray(R, dtype=float).ravel().tolist(),
    })


def random_model(rng, n=3, m=2, density='uniform(-1, 1)', spread=0.2):
    """A well-scaled random model, affine in one parameter d."""
    A0 = rng.normal(size=(n, n)) * 0.5
    A1 = rng.normal(size=(n, n)) * spread
    A = [[f'{float(A0[i, j])!r} + {float(A1[i, j])!r}*d' for j in range(n)] for i in range(n)]
    return flat_model(A, rng.normal(size=(n, m)), np.eye(n), np.eye(m), densities=(density,))


def two_parameter_f16(f16, truncation_note=''):
    """The F-16 with its two uncertain entries driven by two independent parameters."""
    p = dict(f16.source)
    p['model.uncertainty.names'] = ['d', 'e']
    p['model.uncertainty.densities'] = ['uniform(-1, 1)', 'uniform(-1, 1)']
    A = list(p['model.A'])
    A[2] = '-7.2748*(1 + 0.4*d)'
    A[7] = '0.9276*(1 + 0.4*e)'
    p['model.A'] = A
    return model_from_parameters(p)


def coupled_model(nonaffine=True, d=3):
    """The 4-state model of the coupled benchmarks: d uniform parameters on [-1, 1].

    A[1,0] = -exp(0.3 d1) and A[1,1] = -(0.2 + 0.1 d2)**2 (non-affine) or their affine
    versions -(1 + 0.3 d1) and -(0.04 + 0.04 d2); A[3,2] = -(1 + 0.2 d3); d4 and d5
    scale the couplings A[1,2] and A[3,0]. ``dense_reference.coupled_matrices`` is the
    same model written independently.
    """
    names = tuple(f'd{i + 1}' for i in range(d))
    a10, a11 = (('-exp(0.3*d1)', '-(0.2 + 0.1*d2)**2') if nonaffine
                else ('-(1 + 0.3*d1)', '-(0.04 + 0.04*d2)'))
    A = [['0', '1', '0', '0'],
         [a10, a11, '0.1*(1 + 0.5*d4)' if d >= 4 else '0.1', '0'],
         ['0', '0', '0', '1'],
         ['0.1*(1 + 0.5*d5)' if d >= 5 else '0.1', '0', '-(1 + 0.2*d3)', '-0.3']]
    return flat_model(A, [[0.0], [1.0], [0.0], [0.5]], np.eye(4), [[1.0]], names=names,
                      densities=['uniform(-1, 1)'] * d)


def f16_with(f16, density):
    """The F-16 with another density for its parameter d (e.g. 'normal(0, 0.5)')."""
    p = dict(f16.source)
    p['model.uncertainty.densities'] = [density]
    return model_from_parameters(p)
