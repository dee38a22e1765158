"""``pc-robust synthesize`` and ``pc-robust analyze``: design a gain, or certify one."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from pc_robust_ros.core import Method, SynthesisError, SynthesisResult, analyze, design
from pc_robust_ros.core.result_parts import Coverage, Verification
from pc_robust_ros.params import (
    SYNTHESIS_SETTINGS,
    design_arguments,
    resolve_settings,
)

from .common import (
    FileParameters,
    UsageError,
    json_arg,
    params_arg,
    print_json,
    read_files,
    setting_type,
)

__all__ = ['add_synthesize_arguments', 'add_analyze_arguments', 'run_synthesize',
           'run_analyze', 'print_result', 'read_gain']


#: CLI flags of ``synthesize`` and the settings they override.
_SYNTH_FLAGS = {
    'method': 'method', 'order': 'order', 'truncation': 'truncation', 'samples': 'samples',
    'seed': 'seed', 'objective': 'objective', 'theorem': 'theorem',
    'decay_rate': 'decay_rate', 'maximize_decay': 'maximize_decay',
    'cost_bound': 'cost_bound', 'formulation': 'formulation', 'reduce': 'reduce',
    'scenario_beta': 'scenario_beta', 'solver': 'solver',
    'worst_case_reference': 'worst_case_reference', 'sample_time': 'sample_time',
    'coverage': 'coverage', 'confidence': 'confidence',
}


def _design_args(p: argparse.ArgumentParser, theorem: bool = True) -> None:
    tab = {s.name: s for s in SYNTHESIS_SETTINGS}
    p.add_argument('--method', choices=tab['method'].choices, help=tab['method'].description)
    p.add_argument('--order', type=setting_type(tab['order']),
                   help=tab['order'].description)
    p.add_argument('--truncation', choices=tab['truncation'].choices,
                   help=tab['truncation'].description)
    p.add_argument('--samples', type=setting_type(tab['samples']),
                   help=tab['samples'].description)
    p.add_argument('--seed', type=setting_type(tab['seed']),
                   help=tab['seed'].description)
    p.add_argument('--formulation', choices=tab['formulation'].choices,
                   help=tab['formulation'].description)
    p.add_argument('--no-reduce', dest='reduce', action='store_const', const=False,
                   default=None, help='impose the LMI at every node or sample (no hull reduction)')
    p.add_argument('--solver', metavar='{auto,clarabel,cvxopt,cvxpy:NAME}',
                   help=tab['solver'].description)
    p.add_argument('--scenario-beta', type=setting_type(tab['scenario_beta']),
                   help=tab['scenario_beta'].description)
    p.add_argument('--sample-time', type=setting_type(tab['sample_time']), metavar='T',
                   help=tab['sample_time'].description)
    if theorem:
        p.add_argument('--coverage', type=float, metavar='C', help=tab['coverage'].description)
        p.add_argument('--confidence', type=float, metavar='P',
                       help=tab['confidence'].description)
        p.add_argument('--no-worst-case-reference', dest='worst_case_reference',
                       action='store_const', const=False, default=None,
                       help='skip the worst-case design solved for comparison')
        p.add_argument('--objective', choices=tab['objective'].choices,
                       help=tab['objective'].description)
        p.add_argument('--theorem', type=int, choices=(2, 3), help=tab['theorem'].description)
        p.add_argument('--decay-rate', type=setting_type(tab['decay_rate']),
                       help=tab['decay_rate'].description)
        p.add_argument('--maximize-decay', action='store_const', const=True, default=None,
                       help=tab['maximize_decay'].description)
        p.add_argument('--cost-bound', type=setting_type(tab['cost_bound']),
                       help=tab['cost_bound'].description)


def _settings(args: argparse.Namespace) -> tuple[Any, dict[str, Any], FileParameters]:
    """Return the model, the resolved synthesis settings and what was read."""
    read = read_files(args)
    over = {k: getattr(args, a) for a, k in _SYNTH_FLAGS.items() if getattr(args, a, None)
            is not None}
    settings = resolve_settings(SYNTHESIS_SETTINGS, read.parameters, over)
    return read.model(), settings, read


def _fmt_matrix(M: Any, indent: str) -> str:
    rows = np.atleast_2d(np.asarray(M, dtype=float))
    return ('\n' + indent).join('[' + ', '.join(f'{v: .6g}' for v in r) + ']' for r in rows)


def print_result(r: SynthesisResult, model: Any, what: str) -> None:
    """Print a result as a short table."""
    print(what)
    _print_solution(r, model)
    if r.verification.lower_bound_trace_p is not None:
        _print_lower_bound(r.verification)
    _print_blocks(r)
    _print_region(r)
    if r.coverage is not None:
        _print_coverage(r.coverage, r)
    _print_scenario(r)
    _print_worst_case(r, model)
    _print_verification(r.verification)
    print(f'  solve         {r.solve_time_s * 1e3:.1f} ms, {r.n_variables} variables')


def _print_solution(r: SynthesisResult, model: Any) -> None:
    """Print the status, the objectives, the decay rate and the gain."""
    print(f'  status        {r.status} ({r.solver})')
    if r.reason:
        print(f'  notes         {r.reason}')
    if r.K is not None and r.trace_y is not None:
        print(f'  tr Y          {r.trace_y:.6f}')
    if r.p_norm is not None:
        print(f'  ||P||         {r.p_norm:.6g}')
    if r.sample_time:
        how = ('zero-order hold of the continuous model' if model.sample_time == 0 else
               'the model is discrete-time')
        print(f'  sample time   {r.sample_time:g} s, u_k = K x_k held between samples ({how})')
    if r.alpha is not None:
        print(f'  alpha         {r.alpha:.6g}  (decay rate of E[x^T P x] that P certifies)')
    if r.rho is not None:
        print(f'  rho           {r.rho:.6g}  (E[x^T P x] shrinks by at least rho^2 a step)')
    if r.K is not None:
        print(f'  K             {_fmt_matrix(r.K, " " * 16)}')


def _print_lower_bound(v: Verification) -> None:
    """Print the PC lower-bound design's tr P̄ and whether Theorem 1 certifies its gain."""
    cert = ('EMS-stabilising (Theorem 1: rho = '
            f'{v.theorem1_rho:.6g})' if v.ems_stabilising else
            'NOT certified by Theorem 1' if v.ems_stabilising is not None else 'not checked')
    print(f'  lower bound   tr P̄ = {v.lower_bound_trace_p:.6g} (Galerkin Riccati LMI '
          f'residual {v.riccati_lmi_residual:.2g}); the fitted K is {cert}')


def _print_blocks(r: SynthesisResult) -> None:
    """Print the LMI's blocks, their reduction and the formulation."""
    b = r.blocks
    sizes = sorted(set(b.sizes or ()))
    shared = ', '.join(f'{k} {v}' for k, v in (b.shared or {}).items())
    line = (f'{b.count} x size {"/".join(map(str, sizes))}'
            + (f' + shared: {shared}' if shared else ''))
    if b.points is not None and b.hull_vertices is not None:
        line += f'; {b.points} points -> {b.hull_vertices} hull vertices ({b.reduction})'
    elif b.points is not None:
        line += f'; {b.points} points, no reduction'
    print(f'  blocks        {line}')
    print(f'  formulation   {r.formulation}' + (f' ({b.choice})' if b.choice is not None else ''))


def _print_region(r: SynthesisResult) -> None:
    """Print where the certificate holds: a sampled mass, or a set of Δ and its probability."""
    cr = r.certified_region
    if cr.kind == 'sample':
        n = cr.samples
        lmi = ('A_cl^T P A_cl <= exp(-alpha T) P' if r.sample_time else
               'A_cl^T P + P A_cl + alpha P <= 0')
        print(f'  certified     mass {r.certified_mass:.6g} on a seeded sample: '
              f'{round(r.certified_mass * n)} of {n} plants satisfy {lmi}, '
              f'robustly stable {cr.robustly_stable_fraction:.6g};')
        print(f'                mass >= {cr.mass_lower_bound:.6g} at '
              f'{cr.confidence:g} confidence (Clopper-Pearson). Why sampled: '
              f'{cr.description.split(";")[0]}')
    elif cr:
        where = (' x '.join(f'[{lo:.6g}, {hi:.6g}]' for lo, hi in cr.bounds) + ': ') \
            if cr.bounds else ''
        mass = '' if r.certified_mass is None else f', probability {r.certified_mass:.6g}'
        print(f'  certified     {where}{cr.description}{mass} ({cr.mass_method})')


def _print_scenario(r: SynthesisResult) -> None:
    """Print the scenario bounds of a Monte-Carlo design."""
    v = r.verification
    if r.scenario is not None:
        sc = r.scenario
        print(f'  scenario      P(a new plant violates the LMI) <= {sc.a_priori_epsilon:.4g} '
              f'with confidence 1 - {sc.beta:g}: a priori (Campi & Garatti 2008, '
              f'{sc.decision_variables} decision variables)')
        if sc.a_posteriori_epsilon is not None:
            print(f'                <= {sc.a_posteriori_epsilon:.4g} a posteriori from '
                  f'{sc.support_constraints} support constraints (wait and judge, Campi & '
                  f'Garatti 2018; {sc.support_method})')
        else:
            print(f'                a posteriori: {sc.a_posteriori}')
    elif r.scenario_epsilon is not None:
        conf = f'1 - {v.scenario_beta:g}' if v.scenario_beta is not None else '1 - beta'
        print(f'  scenario      P(a new plant violates the LMI) <= {r.scenario_epsilon:.4g} '
              f'with confidence {conf} (a priori, Campi & Garatti 2008, '
              f'{v.scenario_decision_variables} decision variables)')


def _print_worst_case(r: SynthesisResult, model: Any) -> None:
    """Print the gap to the worst-case design, or why it was not computed."""
    reference = r.verification.worst_case_reference or ''
    if r.worst_case_gap is None and reference.startswith('not'):
        print(f'  worst case    {reference}')
    if r.worst_case_gap is not None:
        # A held plant is never affine in Δ: its worst case is on a grid.
        held = bool(r.sample_time) and not model.discrete
        kind = 'vertex' if model.affine and not held else 'grid'
        print(f'  worst case    {100 * r.worst_case_gap:.4g}% less conservative than the '
              f'worst-case ({kind}) design')


def _print_verification(v: Verification) -> None:
    """Print the stability measure on the verification set, the expected cost, the residual."""
    # Discrete time: the spectral radius and the Stein equations; else max Re λ, Lyapunov.
    discrete = v.max_spectral_radius is not None
    measure = ('max |eig(A_d+B_d K)|', v.max_spectral_radius) if discrete else \
        ('max Re eig(A+BK)', v.max_real_eig)
    if measure[1] is not None:
        stable = 'robustly stable' if v.robustly_stable else 'NOT stable everywhere'
        print(f'  verification  {measure[0]} = {measure[1]:.6g} on the '
              f'{v.verification_set}: {stable}')
        if v.expected_cost is not None:
            print(f'                E[tr P_Δ(K)] = {v.expected_cost:.6g} '
                  f'({v.expected_cost_method}{"; Stein equations" if discrete else ""})')
    if v.lmi_residual is not None:
        print(f'                LMI residual (largest eigenvalue) {v.lmi_residual:.3g}')
    for part, why in (v.skipped or {}).items():
        # The checks after a design share a time budget (core/budget.py).
        print(f'  skipped       {part.replace("_", " ")}: {why}')


def _print_coverage(cov: Coverage, r: SynthesisResult) -> None:
    """Print what a coverage design found: the request, the box's faces, the comparisons."""
    objective = 'tr Y' if cov.objective == 'trace_y' else '-tr P'
    met = 'met' if cov.met else 'NOT met'
    mass = r.certified_mass
    got = '' if mass is None else f'certified mass {mass:.6g}'
    if cov.mass_lower_bound is not None:
        got += f' (>= {cov.mass_lower_bound:.6g} at {cov.confidence:g} confidence)'
    print(f'  coverage      asked {cov.requested:g}: {got}, {met}; certificate '
          f'{cov.certificate} ({cov.mass_method})')
    if cov.solves is not None:
        print(f'  box search    {cov.search}, {cov.solves} solves'
              + (f', {cov.box_growths} box growths' if cov.box_growths else ''))
    for f in cov.face_costs or ():
        end = ' (end of the support)' if f.at_support_end else ''
        print(f'    face {f.parameter} {f.face:5s} at {f.position: .6g}{end}: tail '
              f'{f.tail_mass:.4g}, d {objective}/d tail = {f.d_objective_d_tail:.6g}')
    central = cov.central_box
    if central:
        where = ' x '.join(f'[{lo:.6g}, {hi:.6g}]' for lo, hi in central.bounds)
        print(f'  compared      central box {where} (mass {central.mass:.6g}): '
              f'tr Y {central.trace_y:.6f}, tr P {central.trace_p:.6g}')
    pc = cov.pc
    if pc:
        if pc.trace_y is not None:
            print(f'                PC order {pc.order} (Gauss-node box mass '
                  f'{pc.node_box_mass:.6g}, the least order with >= {cov.requested:g}): '
                  f'tr Y {pc.trace_y:.6f}, tr P {pc.trace_p:.6g}')
        else:
            print(f'                PC: {pc.reason}')
    wc = cov.worst_case
    if wc:
        print('                worst case: ' + (
            f'tr Y {wc.trace_y:.6f}, tr P {wc.trace_p:.6g}' if wc.trace_y is not None
            else wc.reason or ''))


def run_synthesize(args: argparse.Namespace) -> int:
    """Design an EMS-stabilising gain (Theorem 3 by default) and verify it."""
    model, settings, read = _settings(args)
    try:
        r = design(model, settings['method'], **design_arguments(settings))
    except SynthesisError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print_json(r.to_dict())
    else:
        # The objective actually solved: max tr Y can be degenerate and switch to min tr P.
        solved = r.verification.objective or settings['objective']
        if r.method == Method.PC_LOWER_BOUND:
            head = (f'{read.names} (model {model.hash}): method {settings["method"]}, max tr '
                    'of a full P̄ on the Galerkin system, K fitted')
        elif r.method == Method.COVERAGE:
            head = (f'{read.names} (model {model.hash}): coverage {settings["coverage"]:g}, '
                    f'theorem 3, objective {solved}')
        else:
            head = (f'{read.names} (model {model.hash}): method {settings["method"]}, '
                    f'theorem {settings["theorem"]}, objective {solved}')
            if str(solved) != str(settings['objective']):
                head += f' (asked: {settings["objective"]})'
        if r.sample_time:
            head += f', discrete time T = {r.sample_time:g} s'

        print_result(r, model, head)
    return 0 if r.ok else 1


def read_gain(path: Path, m: int, n: int) -> np.ndarray:
    """Read K from a synthesize JSON (key "K"), a JSON matrix or a text matrix."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise UsageError(f'cannot read gain file {path}: {exc.strerror}') from None
    try:
        data = json.loads(text)
        K = data['K'] if isinstance(data, dict) else data
        if K is None:
            raise UsageError(f'{path}: the result holds no gain (status {data.get("status")})')
    except json.JSONDecodeError:
        try:
            K = [[float(x) for x in line.replace(',', ' ').split()]
                 for line in text.splitlines() if line.strip() and not line.startswith('#')]
        except ValueError:
            raise UsageError(f'{path}: not JSON and not a matrix of numbers') from None
    try:
        arr = np.array(K, dtype=float)
    except (TypeError, ValueError):
        raise UsageError(f'{path}: K is not a numeric matrix') from None
    if arr.ndim != 2 or arr.shape != (m, n):
        got = 'x'.join(map(str, arr.shape))
        raise UsageError(f'K must be {m}x{n} (inputs x states), got {got}')
    if not np.all(np.isfinite(arr)):
        raise UsageError('K has entries that are not finite')
    return arr


def run_analyze(args: argparse.Namespace) -> int:
    """Certify EMS stability of a given gain with the largest decay rate (Theorem 1)."""
    model, settings, read = _settings(args)
    K = read_gain(args.gain, model.m, model.n)
    r = analyze(model, K, settings['method'], order=settings['order'],
                truncation=settings['truncation'], samples=settings['samples'],
                seed=settings['seed'], formulation=settings['formulation'],
                reduce=settings['reduce'], solver=settings['solver'],
                scenario_beta=settings['scenario_beta'], sample_time=settings['sample_time'])
    if args.json:
        print_json(r.to_dict())
    else:
        print_result(r, model, f'{read.names} (model {model.hash}): Theorem 1 analysis, '
                                f'method {settings["method"]}')
    return 0 if r.ok else 1


def add_synthesize_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``pc-robust synthesize``."""
    params_arg(p)
    _design_args(p)
    json_arg(p)


def add_analyze_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``pc-robust analyze``."""
    params_arg(p)
    p.add_argument('--gain', metavar='FILE', type=Path, required=True,
                   help='a synthesize --json output, or K as a JSON or text matrix (m x n)')
    _design_args(p, theorem=False)
    json_arg(p)
