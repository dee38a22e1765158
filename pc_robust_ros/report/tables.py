"""The comparison as tables: plain text for the terminal, Markdown, and CSV rows."""

from __future__ import annotations

import math
from typing import Any

from pc_robust_ros.analysis.comparison import Comparison
from pc_robust_ros.analysis.summary import DesignSummary, SynthesisFigures

__all__ = ['format_tables', 'tables', 'text_table', 'md_table', 'csv_rows', 'controller',
           'CSV_COLUMNS', 'TEXT_WIDTH']


#: Width of the terminal output.
TEXT_WIDTH = 100


def _g(v: Any, fmt: str = '.4g', width: int = 0) -> str:
    if v is None:
        s = '-'
    elif isinstance(v, float) and math.isinf(v):
        s = 'inf' if v > 0 else '-inf'
    elif isinstance(v, float) and math.isnan(v):
        s = 'nan'
    else:
        try:
            s = format(v, fmt)
        except (TypeError, ValueError):  # a malformed report: show what it holds
            s = str(v)
    return s.rjust(width)


def _pct(v: float | None) -> str:
    return '-' if v is None else f'{100 * v:.1f}%'


def _name(label: str, width: int = 18) -> str:
    return label if len(label) <= width else label[:width - 1] + '…'


def controller(summary: DesignSummary) -> str:
    """Return how a design's gain ran: ``continuous`` or ``ZOH T=0.4 s``."""
    c = summary.controller
    return (c.label if c is not None else None) or 'continuous'


def _sampled(comp: Comparison) -> bool:
    """Return whether a run's gain was sampled, or a design is discrete-time."""
    return any(c is not None and (c.sample_time or c.design_sample_time)
               for c in (d.summary.controller for d in comp.designs))


def _rows_controllers(comp: Comparison) -> tuple[list[str], list[list[str]]]:
    head = ['design', 'controller', 'gain', 'stable', 'diverged', 'E|x(T)|^2', 'cost mean',
            "x0'P x0"]
    rows = []
    for d in comp.designs:
        s = d.summary
        stab, ms, c = s.stability, s.mean_square, s.cost
        kind = (s.controller.design if s.controller is not None else None) or 'continuous'
        rows.append([_name(d.label), controller(s), kind, _pct(stab.stable_fraction),
                     _pct(stab.diverged_fraction), _g(ms and ms.final, '.3e'),
                     _g(c and c.mean), _g(c and c.lyapunov_mean)])
    return head, rows


def _rows_simulation(comp: Comparison) -> tuple[list[str], list[list[str]]]:
    head = ['design', 'plants', 'stable', 'diverged', 'steps', 'E|x0|^2', 'E|x(T)|^2',
            'fit rate', 'cert α']
    rows = []
    for d in comp.designs:
        s = d.summary
        stab, ms, fit, cert = s.stability, s.mean_square, s.decay, s.certificate
        steps = f'{s.steps_read}/{s.steps_expected if s.steps_expected else "?"}'
        if s.truncated:
            steps += '!'
        rows.append([_name(d.label), _g(s.samples, 'd'), _pct(stab.stable_fraction),
                     _pct(stab.diverged_fraction), steps, _g(ms and ms.initial),
                     _g(ms and ms.final, '.3e'), _g(fit and fit.rate, '.4f'),
                     _g(cert and cert.alpha, '.4f')])
    return head, rows


def _rows_cost(comp: Comparison) -> tuple[list[str], list[list[str]]]:
    head = ['design', 'mean', 'p50', 'p95', 'p99', 'worst', "x0'P x0", 'E[tr P]']
    rows = []
    for d in comp.designs:
        c = d.summary.cost
        rows.append([_name(d.label), *(_g(c and getattr(c, k)) for k in (
            'mean', 'p50', 'p95', 'p99', 'worst', 'lyapunov_mean', 'expected_cost_report'))])
    return head, rows


def _rows_synthesis(comp: Comparison) -> tuple[list[str], list[list[str]]]:
    head = ['design', 'status', 'tr Y', '||P||', 'solve ms', 'LMI size', 'cert mass',
            'scen. ε', 'wc gap']
    rows = []
    for d in comp.designs:
        y = d.summary.synthesis
        if y is None:
            rows.append([_name(d.label), 'no report'] + ['-'] * 7)
            continue
        ms = None if y.solve_time_s is None else 1e3 * y.solve_time_s
        rows.append([_name(d.label), str(y.status or '-')[:12],
                     _g(y.trace_y, '.2f'), _g(y.p_norm, '.1f'), _g(ms, '.1f'),
                     _g(y.lmi_size, 'd'), _g(y.certified_mass, '.4f'),
                     _g(y.scenario_epsilon, '.3f'), _g(y.worst_case_gap, '.2e')])
    return head, rows


def text_table(head: list[str], rows: list[list[str]]) -> str:
    """Return a plain-text table: the first column left-aligned, the others right."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(head)]
    lines = ['  '.join(h.ljust(w) if i == 0 else h.rjust(w)
                       for i, (h, w) in enumerate(zip(head, widths, strict=True)))]
    lines.append('  '.join('-' * w for w in widths))
    for r in rows:
        lines.append('  '.join(c.ljust(w) if i == 0 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths, strict=True))))
    return '\n'.join(lines)


def md_table(head: list[str], rows: list[list[str]]) -> str:
    """Return a Markdown table (pipes in cells escaped)."""
    esc = [h.replace('|', '\\|') for h in head]
    lines = ['| ' + ' | '.join(esc) + ' |',
             '|' + '|'.join(':---' if i == 0 else '---:' for i in range(len(head))) + '|']
    for r in rows:
        lines.append('| ' + ' | '.join(c.strip().replace('|', '\\|') for c in r) + ' |')
    return '\n'.join(lines)


def tables(comp: Comparison) -> list[tuple[str, str, list[str], list[list[str]]]]:
    """Return (heading, caption, header, rows) of the tables.

    Simulation, Cost and Synthesis; when a gain ran sampled or a design is
    discrete-time, first a Controllers table that sets them side by side.
    """
    horizon = {d.summary.horizon_s for d in comp.designs if d.summary.horizon_s}
    T = f'T = {max(horizon):g} s' if len(horizon) == 1 else 'T = each run\'s horizon'
    crn = {True: 'common Δ and x0', False: 'NOT common random numbers',
           None: 'common random numbers unknown'}[comp.common_random_numbers]
    sampled = _sampled(comp)
    stable = ('max Re eig(A(Δ)+B(Δ)K) < 0, or for a gain sampled with zero-order hold '
              '(ZOH) at T: ρ(Φ_T+Γ_T K) < 1' if sampled else
              'max Re eig(A(Δ)+B(Δ)K) < 0')
    span = (f'the horizon ({max(horizon):g} s)' if len(horizon) == 1 else
            'each run\'s horizon')
    first = [('Controllers', 'Controllers (each gain as it ran: continuous, u = Kx(t), or '
              'ZOH T, u = Kx(jT) held for T seconds; gain: a continuous- or discrete-time '
              'design; stable: max Re eig(A(Δ)+B(Δ)K) < 0, or ρ(Φ_T+Γ_T K) < 1 when sampled; '
              f'cost: mean ∫ x\'Qx + u\'Ru dt over {span}; x0\'P x0: its '
              'infinite-horizon value)', *_rows_controllers(comp))] if sampled else []
    return [
        *first,
        ('Simulation', f'Simulation ({crn}; stable: {stable}; fit rate: '
         f'decay of E|x|^2 on the last {100 * comp.tail:g}% of the horizon, 1/s; '
         '"!" = cut off)', *_rows_simulation(comp)),
        ('Cost', f'Cost per plant, ∫ x\'Qx + u\'Ru dt over {T}; x0\'P x0: mean '
         'infinite-horizon cost of the same plants; E[tr P]: the report\'s expected cost',
         *_rows_cost(comp)),
        ('Synthesis', 'Synthesis (from the report; LMI size: rows as the paper writes it)',
         *_rows_synthesis(comp)),
    ]


def format_tables(comp: Comparison) -> str:
    """Return the comparison as plain-text tables (one row per design, within 100 columns)."""
    import textwrap

    out = []
    hashes = ', '.join(comp.model_hashes) or 'unknown'
    out.append(f'Design comparison, model {hashes}: {len(comp.designs)} runs')
    width = max(len(d.label) for d in comp.designs)
    for d in comp.designs:
        path = str(d.data.path)
        room = TEXT_WIDTH - width - 4
        if len(path) > room:
            path = '…' + path[-(room - 1):]
        out.append(f'  {d.label.ljust(width)}  {path}')
    for _, title, head, rows in tables(comp):
        out.append('')
        out.extend(textwrap.wrap(title, TEXT_WIDTH))
        out.append(text_table(head, rows))
    certs = [(d.label, d.summary.certificate) for d in comp.designs
             if d.summary.certificate]
    if certs:
        out.append('')
        out.append('Certificates:')
        for lab, c in certs:
            out.extend(textwrap.wrap(f'{lab}: {c.statement}', TEXT_WIDTH,
                                     initial_indent='  ', subsequent_indent='    '))
    return '\n'.join(out)


CSV_COLUMNS = (
    'label', 'design', 'run_id', 'path', 'model_hash', 'samples', 'dt', 'controller',
    'controller_sample_time', 'design_sample_time', 'steps_read',
    'steps_expected', 'truncated', 'horizon_s', 'stable_fraction', 'diverged_fraction',
    'max_real_eig_max', 'mean_square_initial', 'mean_square_final', 'fitted_decay_rate',
    'fit_t_start', 'fit_t_end', 'slowest_plant_rate', 'certified_alpha', 'kappa_p',
    'in_region_fraction', 'covered_fraction', 'bound_holds_covered', 'bound_holds_all',
    'bound_max_ratio_all', 'cost_mean', 'cost_std', 'cost_p50', 'cost_p95', 'cost_p99',
    'cost_worst', 'cost_infinite_count', 'lyapunov_cost_mean', 'expected_cost', 'method',
    'order', 'mc_samples', 'mc_seed', 'status', 'trace_y', 'p_norm', 'solve_time_s',
    'lmi_size', 'certified_mass', 'scenario_epsilon', 'worst_case_gap', 'warnings',
)


#: The CSV columns of the synthesis figures (:class:`SynthesisFigures`): column -> attribute.
_SYNTHESIS_COLUMNS = {
    'expected_cost': 'expected_cost', 'method': 'method', 'order': 'order',
    'mc_samples': 'samples', 'mc_seed': 'seed', 'status': 'status', 'trace_y': 'trace_y',
    'p_norm': 'p_norm', 'solve_time_s': 'solve_time_s', 'lmi_size': 'lmi_size',
    'certified_mass': 'certified_mass', 'scenario_epsilon': 'scenario_epsilon',
    'worst_case_gap': 'worst_case_gap',
}


def _synthesis_columns(y: SynthesisFigures | None) -> dict[str, Any]:
    """Return the synthesis columns of a design's row (empty without a report)."""
    return {col: None if y is None else getattr(y, name)
            for col, name in _SYNTHESIS_COLUMNS.items()}


def csv_rows(comp: Comparison) -> list[dict[str, Any]]:
    """Return one flat row per design, with the keys :data:`CSV_COLUMNS`."""
    return [_csv_row(d.label, d.summary) for d in comp.designs]


def _csv_row(label: str, s: DesignSummary) -> dict[str, Any]:
    stab, ms, fit, cert, cost = s.stability, s.mean_square, s.decay, s.certificate, s.cost
    c = s.controller
    return {
        'label': label, 'design': s.design, 'run_id': s.run_id, 'path': s.path,
        'model_hash': s.model_hash, 'samples': s.samples, 'dt': s.dt,
        'controller': controller(s),
        'controller_sample_time': 0.0 if c is None else c.sample_time,
        'design_sample_time': 0.0 if c is None else c.design_sample_time,
        'steps_read': s.steps_read, 'steps_expected': s.steps_expected,
        'truncated': s.truncated, 'horizon_s': s.horizon_s,
        'stable_fraction': stab.stable_fraction,
        'diverged_fraction': stab.diverged_fraction,
        'max_real_eig_max': stab.max_real_eig_max,
        'mean_square_initial': ms and ms.initial, 'mean_square_final': ms and ms.final,
        'fitted_decay_rate': fit and fit.rate, 'fit_t_start': fit and fit.t_start,
        'fit_t_end': fit and fit.t_end, 'slowest_plant_rate': fit and fit.slowest_plant_rate,
        'certified_alpha': cert and cert.alpha, 'kappa_p': cert and cert.kappa,
        'in_region_fraction': cert and cert.in_region_fraction,
        'covered_fraction': cert and cert.covered_fraction,
        'bound_holds_covered': cert and cert.bound_holds_covered,
        'bound_holds_all': cert and cert.bound_holds_all,
        'bound_max_ratio_all': cert and cert.bound_max_ratio_all,
        'cost_mean': cost and cost.mean, 'cost_std': cost and cost.std,
        'cost_p50': cost and cost.p50, 'cost_p95': cost and cost.p95,
        'cost_p99': cost and cost.p99, 'cost_worst': cost and cost.worst,
        'cost_infinite_count': cost and cost.infinite_count,
        'lyapunov_cost_mean': cost and cost.lyapunov_mean,
        **_synthesis_columns(s.synthesis),
        'warnings': ' | '.join(s.warnings or ()),
    }
