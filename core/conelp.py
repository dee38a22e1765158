"""The structured backend: cvxopt's ``conelp`` with a Schur-complement KKT solver.

cvxopt's cone solver takes the constraint map G as a function and the KKT system of
each interior-point iteration as a user routine: that is its documented way to
exploit structure. Here G is x ↦ F(x) - F0 of the program's
:class:`~pc_robust_ros.core.factored.FactoredGroup` blocks, and the KKT system

    [[0, Aᵀ, Gᵀ], [A, 0, 0], [G, 0, -WᵀW]] [ux, uy, uz] = [bx, by, bz]

is reduced to the Schur complement H = Σ_j Gs_jᵀ Gs_j of the scaled blocks
Gs_j(x) = Q_j (F_j(x) - F_j0) Q_jᵀ (Q_j = rti_jᵀ, cvxopt's Nesterov-Todd scaling),
which the factored blocks form without their dense coefficients
(:meth:`~pc_robust_ros.core.factored.ScaledGroup.schur`), then factored by Cholesky:

    H ux + Aᵀ uy = bx + Gsᵀ(Q bz Qᵀ),   A ux = by,   W uz = Gs(ux) - Q bz Qᵀ.

Every product is taken in the scaled coordinates, as cvxopt's own dense ``chol``
solver does: in the model's coordinates (S = QᵀQ formed first) the late iterations
stalled at a dual residual of 1e-8 on 6 of 7 test models (``docs/numerics.md`` §11).
cvxopt's own stopping rules decide (gap and residuals at 1e-8, the same tolerances as
the dense cvxopt backend); only its ``optimal`` counts.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray
from scipy.linalg.lapack import dormqr

from .errors import PcRobustError
from .factored import FactoredGroup, ScaledGroup, schur_complement, symmetrised
from .names import Status
from .sdp import SDP, SolveOutcome
from .subspace import FEASIBILITY_TOL

__all__ = ['solve_structured', 'relative_excess', 'checked_on_whole_lmi', 'cvxopt_status',
           'STRUCTURED']

FloatArray = NDArray[np.float64]

#: How its outcomes name themselves: cvxopt, with the KKT solver said in the detail.
STRUCTURED = 'cvxopt (factored Schur complement)'
#: Conjugate-gradient steps at most per KKT solve (:func:`_pcg`), and the relative
#: residual at which they stop (1e-15: all 4 steps always, and the held F-16 at order 10
#: ended unknown after 26 iterations in one run; 1e-13: 23 iterations, optimal, and
#: every family member as before; 1e-12: 23 instead of 19 at order 5).
PCG_STEPS = 4
PCG_RTOL = 1e-13
#: Tolerances of cvxopt's stopping rules, as for the dense cvxopt backend. No iterative
#: refinement of the whole KKT system: the conjugate gradients already solve its Schur
#: part to 1e-13, and cvxopt's refinement doubled the solves for the same iterates (9
#: programs of the family and the F-16: the same iteration counts, 4.5 s instead of 9.6 s).
_OPTIONS = {'show_progress': False, 'abstol': 1e-8, 'reltol': 1e-8, 'feastol': 1e-8,
            'maxiters': 200, 'refinement': 0}


class _Equalities:
    """The equalities E x = e by the QR factorisation Eᵀ = Q [R1; 0] (Householder form)."""

    def __init__(self, E: FloatArray) -> None:
        (self._qr, self._tau), R = sla.qr(E.T, mode='raw')
        self.p = E.shape[0]
        self.R1 = np.triu(R[:self.p, :self.p])

    def _apply(self, M: FloatArray, trans: str) -> FloatArray:
        flat = M.ndim == 1
        C = np.asfortranarray(M[:, None] if flat else M)
        out, _, info = dormqr('L', trans, self._qr, self._tau, C, max(1, 64 * C.shape[1]))
        if info != 0:
            raise SingularKktError(f'dormqr returned {info}')
        return out[:, 0] if flat else out

    def qt(self, M: FloatArray) -> FloatArray:
        """Return Qᵀ M."""
        return self._apply(M, 'T')

    def q(self, M: FloatArray) -> FloatArray:
        """Return Q M."""
        return self._apply(M, 'N')


class _TimeLimitError(PcRobustError, RuntimeError):
    """Raised inside cvxopt's iterations when the time limit is spent (caught here)."""


class SingularKktError(PcRobustError, ArithmeticError, RuntimeError):
    """A factorization of the KKT system that failed.

    cvxopt's protocol for a ``kktsolver``: an ArithmeticError while factoring makes
    ``conelp`` end with a singular KKT matrix (or retry from its starting point).
    """


def _view(m: Any) -> FloatArray:
    """Return a writable numpy view of a dense cvxopt matrix (column-major data)."""
    return np.frombuffer(m, dtype=np.float64)


def _lower_symmetric(U: FloatArray) -> FloatArray:
    """Return the symmetric matrices whose lower triangles cvxopt stores."""
    return np.tril(U) + np.tril(U, -1).transpose(0, 2, 1)


class _Blocks:
    """The program's groups and where their blocks sit in cvxopt's 's' vectors."""

    def __init__(self, groups: list[FactoredGroup]) -> None:
        self.groups = groups
        self.offsets = []
        off = 0
        for g in groups:
            self.offsets.append(off)
            off += g.count * g.size * g.size
        self.length = off

    def unpack(self, v: Any) -> list[FloatArray]:
        """Return each group's blocks of an 's' vector, ``(J, K, K)`` views."""
        data = _view(v)
        return [data[o:o + g.count * g.size ** 2].reshape(g.count, g.size, g.size)
                .transpose(0, 2, 1) for g, o in zip(self.groups, self.offsets, strict=True)]

    def pack(self, mats: list[FloatArray], v: Any) -> None:
        """Write each group's (symmetric) blocks into the 's' vector v."""
        data = _view(v)
        for o, M in zip(self.offsets, mats, strict=True):
            data[o:o + M.size] = M.transpose(0, 2, 1).reshape(-1)


def solve_structured(sdp: SDP, time_limit: float = 600.0) -> SolveOutcome:
    """Solve an SDP with cvxopt's ``conelp`` and the factored Schur complement.

    Parameters
    ----------
    sdp
        The program; dense groups are factored one coordinate per term
        (:meth:`FactoredGroup.from_dense`).
    time_limit
        Seconds; checked at each factorization (cvxopt has no time limit of its own).

    Returns
    -------
    SolveOutcome
        With the blocks' dual multipliers ``z`` (one ``(J, K, K)`` array per group,
        for the objective as posed). Never raises for a solver failure.
    """
    import cvxopt
    from cvxopt import solvers

    blocks = _Blocks([g if isinstance(g, FactoredGroup) else FactoredGroup.from_dense(g, sdp.nvar)
                      for g in sdp.groups])
    nvar = sdp.nvar
    cscale = float(np.abs(sdp.c).max()) or 1.0
    E = None if sdp.E is None else np.atleast_2d(np.asarray(sdp.E, dtype=float))
    eq = None if E is None else _Equalities(E)
    stats = {'schur_s': 0.0, 'cholesky_s': 0.0, 'factorizations': 0.0}

    def G(u: Any, v: Any, alpha: float = 1.0, beta: float = 0.0, trans: str = 'N') -> None:
        out = _view(v)
        if trans == 'N':
            x = _view(u)
            new = np.concatenate([g.linear(x).transpose(0, 2, 1).reshape(-1)
                                  for g in blocks.groups])
        else:
            new = sum((g.adjoint(_lower_symmetric(U))
                       for g, U in zip(blocks.groups, blocks.unpack(u), strict=True)),
                      np.zeros(nvar))
        out *= beta
        out += alpha * new

    def kktsolver(W: dict[str, Any]) -> Callable[[Any, Any, Any], None]:
        t0 = time.perf_counter()
        if t0 - started > time_limit:
            raise _TimeLimitError
        rti = W['rti']
        Qs, k = [], 0
        for g in blocks.groups:
            Qs.append(np.stack([np.array(r).T for r in rti[k:k + g.count]]))
            k += g.count
        scaled: list[ScaledGroup] = [g.scaled(Q) for g, Q in zip(blocks.groups, Qs,
                                                                 strict=True)]
        H = schur_complement(scaled)
        t1 = time.perf_counter()
        if eq is not None:
            # Only H on the null space of the equalities is factored, as in cvxopt's own
            # 'chol' solver: there the homogeneous LMI of Theorem 1 is fixed in scale by
            # its equality alone, and H itself turns singular along that scale.
            H = eq.qt(eq.qt(H).T).T
        try:
            cf = sla.cho_factor(H if eq is None else H[eq.p:, eq.p:], check_finite=False)
        except np.linalg.LinAlgError as exc:
            raise SingularKktError(str(exc)) from None
        stats['schur_s'] += t1 - t0
        stats['cholesky_s'] += time.perf_counter() - t1
        stats['factorizations'] += 1

        def solve(x: Any, y: Any, z: Any) -> None:
            bx = _view(x)
            Vs = [symmetrised(Q @ _lower_symmetric(U) @ Q.transpose(0, 2, 1))
                  for Q, U in zip(Qs, blocks.unpack(z), strict=True)]
            rhs = bx + sum((s.adjoint(V) for s, V in zip(scaled, Vs, strict=True)),
                           np.zeros(nvar))
            def apply(v: FloatArray) -> FloatArray:
                return sum((s.adjoint(s.value(v)) for s in scaled), np.zeros(nvar))

            def precondition(r: FloatArray) -> FloatArray:
                return sla.cho_solve(cf, r, check_finite=False)

            if eq is None:
                ux = _pcg(apply, precondition, rhs)
            else:
                # ux = Q [v; w]: E ux = R1ᵀ v = by fixes v; w solves the null-space part.
                by = _view(y)
                v = sla.solve_triangular(eq.R1, by, trans='T')
                fixed = eq.q(np.concatenate([v, np.zeros(nvar - eq.p)]))
                rt = eq.qt(rhs - apply(fixed))
                w = _pcg(lambda u: eq.qt(apply(eq.q(np.concatenate([np.zeros(eq.p), u]))))[
                    eq.p:], precondition, rt[eq.p:])
                ux = fixed + eq.q(np.concatenate([np.zeros(eq.p), w]))
                by[:] = sla.solve_triangular(eq.R1, eq.qt(rhs - apply(ux))[:eq.p])
            bx[:] = ux
            blocks.pack([s.value(ux) - V for s, V in zip(scaled, Vs, strict=True)], z)
        return solve

    h = cvxopt.matrix(np.concatenate([(-g.F0).transpose(0, 2, 1).reshape(-1)
                                      for g in blocks.groups]))
    dims = {'l': 0, 'q': [], 's': [g.size for g in blocks.groups for _ in range(g.count)]}
    kwargs: dict[str, Any] = {}
    if E is not None:
        kwargs = {'A': cvxopt.matrix(E), 'b': cvxopt.matrix(np.atleast_1d(sdp.e).astype(float))}
    t0 = started = time.perf_counter()
    if time_limit <= 0:
        return SolveOutcome(Status.INACCURATE, None, 'cvxopt', f'{STRUCTURED}: no time left', 0,
                            0.0)
    try:
        r = solvers.conelp(cvxopt.matrix(sdp.c / cscale), G, h, dims, kktsolver=kktsolver,
                           options=dict(_OPTIONS), **kwargs)
    except _TimeLimitError:
        return SolveOutcome(Status.INACCURATE, None, 'cvxopt',
                            f'{STRUCTURED}: stopped at the time limit of {time_limit:.3g} s',
                            int(stats['factorizations']), time.perf_counter() - t0, info=stats)
    except (ValueError, ArithmeticError) as exc:
        return SolveOutcome(Status.FAILED, None, 'cvxopt', f'{STRUCTURED} raised {exc}', 0,
                            time.perf_counter() - t0, info=stats)
    elapsed = time.perf_counter() - t0
    raw = r['status']
    status, x = cvxopt_status(r)
    z = None
    if x is not None and r.get('z') is not None:
        z = tuple(cscale * _lower_symmetric(np.array(Z)) for Z in blocks.unpack(r['z']))
    obj = float(r.get('primal objective') or math.nan) * cscale
    info = {**stats, 'relative_gap': float(r.get('relative gap') or math.nan)}
    status, detail = checked_on_whole_lmi(status, x, blocks.groups, info,
                                          f'{STRUCTURED}: {raw}')
    return SolveOutcome(status, x, 'cvxopt', detail, int(r.get('iterations', 0)), elapsed,
                        objective=obj, info=info, z=z)


def _pcg(apply: Callable[[FloatArray], FloatArray],
         precondition: Callable[[FloatArray], FloatArray], rhs: FloatArray,
         steps: int = PCG_STEPS) -> FloatArray:
    """Solve H u = rhs by conjugate gradients on H applied as Gsᵀ Gs, from the Cholesky solve.

    The closed form of H sums parts that can cancel: on the F-16 models its diagonal was
    off by up to 6e-13 relative where the Gram form Gsᵀ Gs had 4e-15, and the iterations
    stalled at a dual residual of 1e-8. Its Cholesky factor still makes an excellent
    preconditioner; the conjugate gradients, with H applied through the blocks, restore
    the accuracy of the Gram form in a step or two (``docs/numerics.md`` §11).
    """
    u = precondition(rhs)
    r = rhs - apply(u)
    best, best_norm = u, float(np.linalg.norm(r))
    floor = PCG_RTOL * max(float(np.linalg.norm(rhs)), 1e-300)
    z = precondition(r)
    d = z
    rz = float(r @ z)
    for _ in range(steps):
        if best_norm <= floor or rz <= 0:
            break
        Hd = apply(d)
        dHd = float(d @ Hd)
        if not dHd > 0:
            break
        a = rz / dHd
        u = u + a * d
        r = r - a * Hd
        norm = float(np.linalg.norm(r))
        if norm < best_norm:
            best, best_norm = u, norm
        z = precondition(r)
        rz_new = float(r @ z)
        d = z + (rz_new / rz) * d
        rz = rz_new
    return best


def cvxopt_status(r: dict[str, Any]) -> tuple[Status, FloatArray | None]:
    """Return the status of a cvxopt result and its x (None when it is no usable point)."""
    status = {'optimal': Status.OPTIMAL, 'primal infeasible': Status.INFEASIBLE,
              'dual infeasible': Status.UNBOUNDED}.get(r['status'], Status.INACCURATE)
    x = np.array(r['x'], dtype=float).ravel() if r.get('x') is not None else None
    if status in (Status.INFEASIBLE, Status.UNBOUNDED) or (
            x is not None and not np.all(np.isfinite(x))):
        x = None
    return status, x


def checked_on_whole_lmi(status: Status, x: FloatArray | None, groups: Sequence[Any],
                         info: dict[str, float], detail: str) -> tuple[Status, str]:
    """Return the status and detail of an answer once checked on the whole LMI.

    An optimal answer must hold on every block of ``groups`` at ``x``, not only to the
    solver's residuals: λ_max/||M|| <= ``FEASIBILITY_TOL`` (recorded in ``info`` as
    ``max_eig_relative``), else it is inaccurate and the detail says why.
    """
    if status is not Status.OPTIMAL or x is None:
        return status, detail
    excess = relative_excess([g.value(x) for g in groups])
    info['max_eig_relative'] = excess
    if excess > FEASIBILITY_TOL:
        return Status.INACCURATE, (f'{detail}, but a block has λ_max/||M|| = {excess:.1e} > '
                                   f'{FEASIBILITY_TOL:g} at the returned point')
    return status, detail


def relative_excess(values: list[FloatArray]) -> float:
    """Return λ_max(M) / ||M||_2 of the whole LMI M = blkdiag(every block of ``values``)."""
    w = [np.linalg.eigvalsh(symmetrised(M)) for M in values]
    top = max(float(v[:, -1].max()) for v in w)
    norm = max(float(np.abs(v).max()) for v in w)
    return top / max(norm, 1e-300)
