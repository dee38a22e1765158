"""The uncertain linear model x' = A(Δ)x + B(Δ)u with random parameters Δ.

A model holds the random parameters (a name and a density each), the entry
expressions of A(Δ) and B(Δ), and the cost weights Q and R. Its
:attr:`UncertainModel.structure` splits the dependence into

    A(Δ) = A_0 + sum_k g_k(Δ) A_k,   B(Δ) = B_0 + sum_k g_k(Δ) B_k,

where each ``g_k`` is a monomial of the parameters, or a non-polynomial entry
expression. The model is *affine* when every ``g_k`` is a single parameter.

A model is continuous-time (``sample_time`` 0, x' = A x + B u) or discrete-time
(``sample_time`` T > 0, x_{k+1} = A x_k + B u_k). A discrete model either gives
A and B as A_d and B_d (``model.sample_time`` in a model file), or holds a
continuous one by zero-order hold (:meth:`UncertainModel.held`,
:mod:`pc_robust_ros.core.zoh`): then ``A`` and ``B`` stay the continuous
expressions and :attr:`~UncertainModel.structure` and
:meth:`~UncertainModel.matrices` give the held plant.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .checks import check_sample_time, check_shape
from .densities import Density, parse_density
from .errors import ModelError
from .expr import Expr, ExpressionError, parse_expression, shorten
from .structure import DependenceTerm, Structure
from .zoh import zoh, zoh_structure

__all__ = ['RandomParameter', 'UncertainModel', 'parse_matrix']

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RandomParameter:
    """One random parameter: a name usable in entry expressions, and its density."""

    name: str
    density: Density


def _exponent_label(e: tuple[int, ...], names: Sequence[str]) -> str:
    parts = []
    for n, k in zip(names, e, strict=True):
        if k == 1:
            parts.append(n)
        elif k > 1:
            parts.append(f'{n}**{k}')
    return '*'.join(parts)


@dataclass(frozen=True)
class UncertainModel:
    """A linear model with random parameters, and the cost weights of Theorem 3.

    Build one with :meth:`from_arrays` (affine, from matrices), or from a model
    file with :func:`pc_robust_ros.params.load_model`; the constructor takes
    already-parsed parts.

    Attributes
    ----------
    parameters
        The random parameters Δ_1..Δ_d (independent).
    A, B
        Entry expressions, n x n and n x m (tuples of rows).
    Q, R
        Cost weights: Q symmetric positive semidefinite, R positive definite.
    states, inputs
        Names of the states and inputs.
    source
        The record the model was built from, as its builder keeps it (the params
        layer: its flat ``model.*`` parameters). The hash is taken over it; core never
        reads its keys.
    sample_time
        0: continuous time. T > 0: discrete time with period T seconds.
    hold
        With ``sample_time`` > 0: A and B are continuous and the plant is their
        zero-order hold over T (see :meth:`held`); otherwise they are A_d and B_d.
    """

    parameters: tuple[RandomParameter, ...]
    A: tuple[tuple[Expr, ...], ...]
    B: tuple[tuple[Expr, ...], ...]
    Q: FloatArray
    R: FloatArray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    source: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    sample_time: float = 0.0
    hold: bool = False

    def __post_init__(self) -> None:
        n, m = len(self.states), len(self.inputs)
        T = check_sample_time(self.sample_time, positive=False, name='model.sample_time',
                              error=ModelError)
        object.__setattr__(self, 'sample_time', T)
        if self.hold and T <= 0:
            raise ModelError('a zero-order hold needs a sample time > 0')
        if n < 1 or m < 1:
            raise ModelError(f'model needs at least one state and one input, got n={n}, m={m}')
        if len(self.A) != n or any(len(r) != n for r in self.A):
            raise ModelError(f'model.A must be {n}x{n}')
        if len(self.B) != n or any(len(r) != m for r in self.B):
            raise ModelError(f'model.B must be {n}x{m}')
        names = [p.name for p in self.parameters]
        if not names:
            raise ModelError('model.uncertainty.names must list at least one random parameter')
        if len(set(names)) != len(names):
            raise ModelError(f'model.uncertainty.names has duplicates: {names}')
        Q = check_shape(self.Q, n, n, 'model.Q', ModelError)
        R = check_shape(self.R, m, m, 'model.R', ModelError)
        _check_weight(Q, 'model.Q', definite=False)
        _check_weight(R, 'model.R', definite=True)
        object.__setattr__(self, 'Q', Q)
        object.__setattr__(self, 'R', R)

    @classmethod
    def from_arrays(cls, A: Any, B: Any, Q: Any, R: Any, densities: Sequence[Density | str], *,
                    names: Sequence[str] | None = None, states: Sequence[str] | None = None,
                    inputs: Sequence[str] | None = None) -> UncertainModel:
        """Build an affine model ``A(Δ) = A_0 + Σ_i Δ_i A_i``, ``B(Δ) = B_0 + Σ_i Δ_i B_i``.

        Parameters
        ----------
        A
            ``[A_0, A_1, ..., A_k]``, each n x n, k <= d (a single n x n array is
            ``[A_0]``); a list shorter than d + 1 means A depends on the first
            parameters only.
        B
            ``[B_0, B_1, ...]``, each n x m, likewise (``[B_0]``: B is constant).
        Q, R
            The cost weights: n x n positive semidefinite, m x m positive definite.
        densities
            One density per parameter, as in a model file (``'uniform(-1, 1)'``)
            or as :class:`~pc_robust_ros.core.densities.Density` objects.
        names
            Parameter names (default ``d`` for one parameter, else ``d1 .. dd``).
        states, inputs
            State and input names (default ``x1 .. xn`` and ``u1 .. um``).

        Returns
        -------
        UncertainModel

        Raises
        ------
        ModelError
            Naming the argument: wrong shapes, a list longer than d + 1, a bad density.

        Examples
        --------
        >>> m = UncertainModel.from_arrays([[[0.0]], [[1.0]]], [[[1.0]]], [[1.0]], [[1.0]],
        ...                                ['uniform(-1, 1)'])
        >>> str(m.A[0][0])
        'd'
        """
        dens = [parse_density(d) if isinstance(d, str) else d for d in densities]
        d = len(dens)
        if d < 1:
            raise ModelError('densities must give at least one random parameter')
        names = tuple(names) if names is not None else (
            ('d',) if d == 1 else tuple(f'd{i + 1}' for i in range(d)))
        if len(names) != d:
            raise ModelError(f'names has {len(names)} entries, densities {d}')
        As = _coefficient_list(A, 'A', d)
        n = As[0].shape[0] if As[0].ndim == 2 else 0
        Bs = _coefficient_list(B, 'B', d)
        m = Bs[0].shape[1] if Bs[0].ndim == 2 else 0
        As = [check_shape(a, n, n, f'A[{k}]', ModelError) for k, a in enumerate(As)]
        Bs = [check_shape(b, n, m, f'B[{k}]', ModelError) for k, b in enumerate(Bs)]
        states = tuple(states) if states is not None else tuple(f'x{i + 1}' for i in range(n))
        inputs = tuple(inputs) if inputs is not None else tuple(f'u{i + 1}' for i in range(m))
        variables = [Expr('var', name=nm) for nm in names]
        return cls(
            parameters=tuple(RandomParameter(nm, dn) for nm, dn in zip(names, dens, strict=True)),
            A=_affine_entries(As, variables), B=_affine_entries(Bs, variables),
            Q=check_shape(Q, n, n, 'Q', ModelError), R=check_shape(R, m, m, 'R', ModelError),
            states=states, inputs=inputs)

    # -- time -----------------------------------------------------------------
    @property
    def discrete(self) -> bool:
        """Return True for a discrete-time model (``sample_time`` > 0)."""
        return self.sample_time > 0

    def held(self, sample_time: float) -> UncertainModel:
        """Return the discrete-time model a sampled controller of period T sees.

        A continuous model is held by zero-order hold over ``sample_time``; a
        discrete model is returned as it is when its period is ``sample_time``.

        Raises
        ------
        ModelError
            For a sample time that is not > 0, or a discrete model of another period.
        """
        T = check_sample_time(sample_time, positive=True, error=ModelError)
        if self.discrete:
            if abs(self.sample_time - T) > 1e-12 * max(T, self.sample_time):
                raise ModelError(
                    f'the model is discrete-time with sample time {self.sample_time:g} s; '
                    f'it cannot be designed at sample time {T:g} s (give the continuous '
                    'model to discretise it)')
            return self
        return replace(self, sample_time=T, hold=True)

    def continuous_model(self) -> UncertainModel:
        """Return the continuous model a held model discretises (self otherwise)."""
        return self._continuous if self.hold else self

    @cached_property
    def _continuous(self) -> UncertainModel:
        # One object, so that its parsed structure is built once, not at every plant.
        return replace(self, sample_time=0.0, hold=False)

    # -- sizes --------------------------------------------------------------
    @property
    def n(self) -> int:
        """Return the number of states."""
        return len(self.states)

    @property
    def m(self) -> int:
        """Return the number of inputs."""
        return len(self.inputs)

    @property
    def d(self) -> int:
        """Return the number of random parameters."""
        return len(self.parameters)

    @property
    def names(self) -> tuple[str, ...]:
        """Return the parameter names."""
        return tuple(p.name for p in self.parameters)

    @property
    def densities(self) -> tuple[Density, ...]:
        """Return the parameter densities."""
        return tuple(p.density for p in self.parameters)

    @property
    def bounded(self) -> bool:
        """Return True when every parameter has bounded support."""
        return all(p.density.bounded for p in self.parameters)

    # -- dependence ---------------------------------------------------------
    @cached_property
    def structure(self) -> Structure:
        """Return the split of A(Δ), B(Δ) into constant and Δ-dependent terms."""
        if self.hold:
            return zoh_structure(self.continuous_model(), self.sample_time)
        n, m, names = self.n, self.m, self.names
        A0, B0 = np.zeros((n, n)), np.zeros((n, m))
        terms: dict[Any, dict[str, Any]] = {}

        def add(key: Any, label: str, exps: Any, expr: Any, mat: str, i: int, j: int,
                c: float) -> None:
            t = terms.setdefault(key, {'label': label, 'exps': exps, 'expr': expr,
                                       'A': np.zeros((n, n)), 'B': np.zeros((n, m))})
            t[mat][i, j] += c

        for mat, rows, base in (('A', self.A, A0), ('B', self.B, B0)):
            for i, row in enumerate(rows):
                for j, e in enumerate(row):
                    poly = e.polynomial(names)
                    if poly is None:
                        key = ('expr', str(e))
                        add(key, str(e), None, e, mat, i, j, 1.0)
                        continue
                    for exps, c in poly.items():
                        if sum(exps) == 0:
                            base[i, j] += c
                        else:
                            add(('mono', exps), _exponent_label(exps, names), exps, None,
                                mat, i, j, c)
        # Monomials by degree, then non-polynomial terms; each group by label.
        ordered = sorted(terms.values(), key=lambda t: (
            t['exps'] is None, sum(t['exps']) if t['exps'] else 0, t['label']))
        return Structure(
            A0=A0, B0=B0,
            terms=tuple(DependenceTerm(label=t['label'], exponents=t['exps'], expr=t['expr'],
                                       A=t['A'], B=t['B']) for t in ordered),
        )

    @property
    def affine(self) -> bool:
        """Return True when A(Δ) and B(Δ) are affine in Δ."""
        return self.structure.affine

    def matrices(self, points: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return A(Δ) and B(Δ) at points of shape ``(q, d)``.

        Returns
        -------
        A, B : numpy.ndarray
            Shapes ``(q, n, n)`` and ``(q, n, m)``.

        Raises
        ------
        ModelError
            If an entry is not finite at one of the points.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, self.d)
        if self.hold:
            return zoh(*self.continuous_model().matrices(pts), self.sample_time)
        s = self.structure
        A, B = s.matrices(s.coefficients(pts, self.names))
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            bad = np.where(~np.isfinite(A).all(axis=(1, 2)) | ~np.isfinite(B).all(axis=(1, 2)))
            raise ModelError(f'A(Δ) or B(Δ) is not finite at Δ = {pts[bad[0][0]].tolist()}')
        return A, B

    def closed_loop(self, K: Any, points: FloatArray) -> FloatArray:
        """Return A(Δ) + B(Δ) K at points of shape ``(q, d)``: shape ``(q, n, n)``.

        Raises
        ------
        ArgumentError
            If ``K`` is not m x n, naming it.
        """
        A, B = self.matrices(points)
        return A + B @ check_shape(K, self.m, self.n, 'K')

    def mean_point(self) -> FloatArray:
        """Return E[Δ], shape ``(d,)``."""
        return self._nominal[0].copy()

    def nominal(self) -> tuple[FloatArray, FloatArray]:
        """Return A and B at the mean of Δ."""
        return self._nominal[1].copy(), self._nominal[2].copy()

    @cached_property
    def _nominal(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        mean = np.array([p.density.mean() for p in self.parameters])
        A, B = self.matrices(mean[None, :])
        return mean, A[0], B[0]

    # -- identity -------------------------------------------------------------
    def identity(self) -> dict[str, Any]:
        """Return what defines the model, for its hash.

        The record it was built from (``source``) when its builder gave one, else its
        own description; a held model is its continuous model and the period of the hold.
        """
        if self.hold:
            return {'held': self.continuous_model().identity(), 'sample_time': self.sample_time}
        if self.source:
            return dict(self.source)
        return {
            'states': list(self.states), 'inputs': list(self.inputs),
            'parameters': [[p.name, p.density.spec()] for p in self.parameters],
            'A': [str(e) for row in self.A for e in row],
            'B': [str(e) for row in self.B for e in row],
            'Q': self.Q.ravel().tolist(), 'R': self.R.ravel().tolist(),
            'sample_time': self.sample_time,
        }

    @cached_property
    def hash(self) -> str:
        """Return a short, stable hash of the model's :meth:`identity`."""
        blob = json.dumps(self.identity(), sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def summary(self, written: Mapping[str, Sequence[Any]] | None = None) -> str:
        """Return a human-readable description of the model.

        ``written``: the entries of A and B (``{'A': [...], 'B': [...]}``, row-major) as
        the user wrote them, shown for the uncertain ones instead of their parsed form.
        """
        time = ('continuous time' if not self.discrete else
                f'zero-order hold of the continuous model over T = {self.sample_time:g} s'
                if self.hold else f'discrete time, sample time {self.sample_time:g} s')
        lines = [f'time: {time}', f'states ({self.n}): {", ".join(self.states)}',
                 f'inputs ({self.m}): {", ".join(self.inputs)}',
                 f'random parameters ({self.d}):']
        for p in self.parameters:
            d = p.density
            lo, hi = d.support
            lines.append(f'  {p.name} ~ {d.spec()}  [{d.family}]  support [{lo:g}, {hi:g}], '
                         f'mean {d.mean():.6g}, std {math.sqrt(d.var()):.6g}')
        s = self.structure
        kind = 'affine' if s.affine else ('polynomial' if s.polynomial else 'non-polynomial')
        lines.append(f'dependence: {kind}, {len(s.terms)} term(s): '
                     + (', '.join(t.label for t in s.terms) or 'none (deterministic)'))
        for mat in ('A', 'B'):
            rows = getattr(self, mat)
            shown = (written or {}).get(mat)
            unc = [(i, j) for i, r in enumerate(rows) for j, e in enumerate(r)
                   if not e.is_constant()]

            def text(i: int, j: int, rows: Any = rows, shown: Any = shown) -> str:
                return str(shown[i * len(rows[0]) + j]) if shown else str(rows[i][j])

            lines.append(f'  uncertain {mat} entries: '
                         + (', '.join(f'{mat}[{i},{j}] = {text(i, j)}' for i, j in unc)
                            or 'none'))
        lines.append(f'Q eigenvalues: {np.array2string(np.linalg.eigvalsh(self.Q), precision=3)}')
        lines.append(f'R eigenvalues: {np.array2string(np.linalg.eigvalsh(self.R), precision=3)}')
        lines.append(f'model hash: {self.hash}')
        return '\n'.join(lines)


def _check_weight(M: FloatArray, name: str, definite: bool) -> None:
    scale = max(1.0, float(np.abs(M).max()))
    if not np.allclose(M, M.T, rtol=0, atol=1e-12 * scale):
        raise ModelError(f'{name} must be symmetric (max |{name} - {name}^T| = '
                         f'{np.abs(M - M.T).max():.3g})')
    w = np.linalg.eigvalsh(0.5 * (M + M.T))
    if definite and w.min() <= 1e-14 * scale:
        raise ModelError(f'{name} must be positive definite (smallest eigenvalue {w.min():.3g})')
    if not definite and w.min() < -1e-12 * scale:
        raise ModelError(f'{name} must be positive semidefinite '
                         f'(smallest eigenvalue {w.min():.3g})')


def parse_matrix(values: Sequence[Any], rows: int, cols: int, name: str,
                 names: Sequence[str]) -> tuple[tuple[Expr, ...], ...]:
    """Parse a row-major list of entries into a matrix of expressions.

    Raises
    ------
    ModelError
        Naming the matrix, row and column of a bad entry, or a wrong length.
    """
    vals = list(values)
    if len(vals) != rows * cols:
        raise ModelError(f'{name} must have {rows}x{cols} = {rows * cols} entries '
                         f'(row-major), got {len(vals)}')
    out = []
    for i in range(rows):
        row = []
        for j in range(cols):
            try:
                row.append(parse_expression(vals[i * cols + j], tuple(names)))
            except ExpressionError as exc:
                entry = shorten(vals[i * cols + j])
                raise ModelError(f'{name}[{i},{j}] = {entry}: {exc}') from None
        out.append(tuple(row))
    return tuple(out)


def _coefficient_list(M: Any, name: str, d: int) -> list[FloatArray]:
    """Return ``[M_0, M_1, ...]`` as float arrays from a list or a single 2-d array."""
    try:
        arr = np.asarray(M, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is not None and arr.ndim == 2:
        return [arr]
    try:
        out = [np.asarray(a, dtype=float) for a in M]
    except (TypeError, ValueError) as exc:
        raise ModelError(f'{name} must be a list of numeric matrices [{name}0, {name}1, ...]: '
                         f'{exc}') from None
    if not 1 <= len(out) <= d + 1:
        raise ModelError(f'{name} must list 1 to {d + 1} matrices ({name}0 and one per '
                         f'parameter), got {len(out)}')
    if out[0].ndim != 2:
        raise ModelError(f'{name}[0] must be a 2-d matrix, got shape {out[0].shape}')
    return out


def _affine_entries(mats: Sequence[FloatArray], variables: Sequence[Expr]
                    ) -> tuple[tuple[Expr, ...], ...]:
    """Return the entries ``M_0[i, j] + Σ_k M_k[i, j] Δ_k`` as expressions (zero terms left out)."""
    rows, cols = mats[0].shape
    out = []
    for i in range(rows):
        row = []
        for j in range(cols):
            expr: Expr | None = None
            if mats[0][i, j] != 0.0:
                expr = Expr('num', value=float(mats[0][i, j]))
            for M, var in zip(mats[1:], variables, strict=False):
                if M[i, j] == 0.0:
                    continue
                term = var if M[i, j] == 1.0 else Expr('mul', args=(
                    Expr('num', value=float(M[i, j])), var))
                expr = term if expr is None else Expr('add', args=(expr, term))
            row.append(expr if expr is not None else Expr('num', value=0.0))
        out.append(tuple(row))
    return tuple(out)

