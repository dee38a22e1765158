"""What the sweep shows: per-size statistics and the paper's claim, measured."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from pc_robust_ros.core.names import Method, Status

__all__ = ['size_statistics', 'headline', 'format_headline', 'solve_ok']


def solve_ok(row: dict[str, Any]) -> bool:
    """Return True for a row of an optimal solve with a certificate (‖P*‖ known)."""
    return row['status'] == Status.OPTIMAL and row['p_norm'] is not None


def size_statistics(rows: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """Return the per-size statistics the figure plots.

    Parameters
    ----------
    rows
        Rows of the log.

    Returns
    -------
    dict
        ``worst_case``: its row or None; ``pc``: one entry per order (lmi_size,
        trace_y, p_norm, certified_mass, solve_time_s, status); ``mc``: one
        entry per sample size with ``n`` repeats, ``n_optimal``, and the mean,
        std (population, ddof 0, as in docs/numerics.md §7), 5th and 95th percentile
        of trace_y, p_norm, certified_mass, solve_time_s and wall_time_s over
        the optimal repeats.
    """
    rows = list(rows)
    wc = [r for r in rows if r['method'] == Method.WORST_CASE]
    pc = sorted((r for r in rows if r['method'] == Method.PC), key=lambda r: r['order'])
    out: dict[str, Any] = {
        Method.WORST_CASE.value: wc[-1] if wc else None,
        Method.PC.value: [{k: r[k] for k in ('order', 'lmi_size', 'n_variables', 'trace_y',
                                             'p_norm', 'certified_mass', 'solve_time_s',
                                             'wall_time_s', 'status')}
                          for r in pc],
        Method.MC.value: [],
    }
    for S in sorted({r['samples'] for r in rows if r['method'] == Method.MC}):
        grp = [r for r in rows if r['method'] == Method.MC and r['samples'] == S]
        good = [r for r in grp if solve_ok(r)]
        e: dict[str, Any] = {'samples': S, 'lmi_size': max((r['lmi_size'] or 0) for r in grp)
                             or None, 'n': len(grp), 'n_optimal': len(good)}
        for k in ('trace_y', 'p_norm', 'certified_mass', 'solve_time_s', 'wall_time_s'):
            v = np.array([r[k] for r in good if r[k] is not None], dtype=float)
            e[k] = {
                'mean': float(v.mean()) if v.size else None,
                'std': float(v.std()) if v.size else None,
                'p05': float(np.quantile(v, 0.05)) if v.size else None,
                'p95': float(np.quantile(v, 0.95)) if v.size else None,
            }
        out[Method.MC].append(e)
    return out


def _settles(entries: list[tuple[Any, bool]]) -> Any:
    """Return the first x from which the criterion holds at x and at every larger x."""
    first = None
    for x, ok in entries:
        if ok and first is None:
            first = x
        elif not ok:
            first = None
    return first


def headline(rows: Iterable[dict[str, Any]], *, p_tol: float = 0.01, y_tol: float = 1e-3,
             confidence: float = 0.95, mass_order: int = 10) -> dict[str, Any]:
    """Measure the paper's claim: how large a problem PC and MC need to converge.

    Definitions (only solves with status ``optimal`` count as values):

    - The converged value is the worst-case (vertex) design's ||P*|| and tr Y*
      when its solve is in ``rows`` and optimal (bounded support, docs/numerics.md §6);
      otherwise the highest PC order's.
    - A design is *within* ``tol`` when ``|v - v_conv| / |v_conv| <= tol``.
    - PC needs the size of the lowest order from which that order and every
      higher order of the sweep are within the tolerance.
    - MC *in the mean* needs the smallest S from which, at that S and every
      larger one, the mean over the optimal repeats is within the tolerance.
    - MC *at 95 %* (``confidence``) needs the smallest S from which, at that S
      and every larger one, at least 95 % of all repeats run (a solve that is
      not optimal counts as a miss) are within the tolerance.
    - Sizes are ``lmi_size``; the ratio is MC size / PC size.
    - Equal certified mass: PC of order ``mass_order`` (or the highest order
      below it) against the smallest S whose mean certified mass is at least
      PC's; ``mc_samples_interpolated`` interpolates the MC mean mass
      log-linearly in S.

    Parameters
    ----------
    rows
        Rows of the log (one sweep).
    p_tol
        Relative tolerance on ||P*|| (default 1 %).
    y_tol
        Relative tolerance on tr Y* (default 0.1 %).
    confidence
        Fraction of repeats for the MC "at 95 %" figure.
    mass_order
        PC order of the equal-certified-mass comparison.

    Returns
    -------
    dict
        JSON-able; the keys are described by ``definitions`` inside it.
    """
    rows = list(rows)
    sizes = size_statistics(rows)
    pc = [e for e in sizes[Method.PC] if e['status'] == Status.OPTIMAL and e['p_norm'] is not None]
    ref = _converged(sizes[Method.WORST_CASE], pc)
    # When the reference is the highest PC order, that order is trivially within: leave it out.
    ref_order = pc[-1]['order'] if ref['source'] not in (None, Method.WORST_CASE) else None
    pc_judged = [e for e in sizes[Method.PC] if e['order'] != ref_order]
    counts, others = _statuses(rows)
    return {
        'converged': ref,
        'p_norm': _criterion(rows, sizes, pc_judged, ref, 'p_norm', p_tol, confidence),
        'trace_y': _criterion(rows, sizes, pc_judged, ref, 'trace_y', y_tol, confidence),
        'equal_mass': _equal_mass(pc, sizes[Method.MC], mass_order),
        'status_counts': counts,
        'not_optimal': others,
        'confidence': confidence,
        'definitions': _definitions(confidence, mass_order),
    }


def _converged(wc: dict[str, Any] | None, pc: list[dict[str, Any]]) -> dict[str, Any]:
    """Return the converged values: the worst-case design's, else the highest PC order's."""
    if wc is not None and solve_ok(wc):
        return {'source': Method.WORST_CASE.value, 'p_norm': wc['p_norm'],
                'trace_y': wc['trace_y'], 'lmi_size': wc['lmi_size']}
    if pc:
        return {'source': f'pc order {pc[-1]["order"]}', 'p_norm': pc[-1]['p_norm'],
                'trace_y': pc[-1]['trace_y'], 'lmi_size': pc[-1]['lmi_size'],
                'note': 'no optimal worst-case design (unbounded support?): the highest PC '
                        'order stands in for the limit, which for unbounded support need not '
                        'exist (docs/numerics.md §5)'}
    return {'source': None, 'p_norm': None, 'trace_y': None, 'lmi_size': None}


def _criterion(rows: list[dict[str, Any]], sizes: dict[str, Any],
               pc_judged: list[dict[str, Any]], ref: dict[str, Any], k: str, tol: float,
               confidence: float) -> dict[str, Any]:
    """Return the sizes from which PC and MC stay within ``tol`` of the converged ``k``."""
    def within(v: float | None) -> bool:
        return v is not None and ref[k] is not None and abs(v - ref[k]) <= tol * abs(ref[k])

    pc_order = _settles([(e['order'], e['status'] == Status.OPTIMAL and within(e[k]))
                         for e in pc_judged])
    pc_size = next((e['lmi_size'] for e in sizes[Method.PC] if e['order'] == pc_order), None)
    mean_S = _settles([(e['samples'], within(e[k]['mean'])) for e in sizes[Method.MC]])
    frac = {}
    for e in sizes[Method.MC]:
        grp = [r for r in rows if r['method'] == Method.MC and r['samples'] == e['samples']]
        frac[e['samples']] = sum(solve_ok(r) and within(r[k]) for r in grp) / len(grp)
    conf_S = _settles([(S, f >= confidence) for S, f in frac.items()])
    size = {e['samples']: e['lmi_size'] for e in sizes[Method.MC]}
    mean_size = size.get(mean_S)
    conf_size = size.get(conf_S)
    return {
        'tolerance': tol,
        'pc_order': pc_order, 'pc_lmi_size': pc_size,
        'mc_mean_samples': mean_S, 'mc_mean_lmi_size': mean_size,
        'mc_confidence_samples': conf_S, 'mc_confidence_lmi_size': conf_size,
        'ratio_mean': None if not (pc_size and mean_size) else mean_size / pc_size,
        'ratio_confidence': None if not (pc_size and conf_size) else conf_size / pc_size,
        'mc_fraction_within': {str(S): f for S, f in frac.items()},
    }


def _equal_mass(pc: list[dict[str, Any]], mc: list[dict[str, Any]], mass_order: int
                ) -> dict[str, Any] | None:
    """Return PC of order ``mass_order`` against the smallest S of at least its mass."""
    cands = [e for e in pc if e['order'] <= mass_order and e['certified_mass'] is not None]
    mc_mass = [(e['samples'], e['certified_mass']['mean'], e) for e in mc
               if e['certified_mass']['mean'] is not None]
    if not (cands and mc_mass):
        return None
    p = cands[-1]
    m_pc = p['certified_mass']
    hit = next(((S, m, e) for S, m, e in mc_mass if m >= m_pc), None)
    interp = None
    xs = np.log([S for S, _, _ in mc_mass])
    ms = np.array([m for _, m, _ in mc_mass])
    if ms.size >= 2 and ms.min() <= m_pc <= ms.max() and np.all(np.diff(ms) > 0):
        interp = float(np.exp(np.interp(m_pc, ms, xs)))
    return {
        'pc_order': p['order'], 'pc_lmi_size': p['lmi_size'], 'pc_certified_mass': m_pc,
        'pc_p_norm': p['p_norm'], 'pc_trace_y': p['trace_y'],
        'mc_samples': None if hit is None else hit[0],
        'mc_lmi_size': None if hit is None else hit[2]['lmi_size'],
        'mc_certified_mass_mean': None if hit is None else hit[1],
        'mc_p_norm_mean': None if hit is None else hit[2]['p_norm']['mean'],
        'mc_p_norm_std': None if hit is None else hit[2]['p_norm']['std'],
        'mc_trace_y_mean': None if hit is None else hit[2]['trace_y']['mean'],
        'ratio': None if hit is None or not p['lmi_size'] else
        hit[2]['lmi_size'] / p['lmi_size'],
        'mc_samples_interpolated': interp,
    }


def _statuses(rows: list[dict[str, Any]]
              ) -> tuple[dict[str, dict[str, int]], list[dict[str, Any]]]:
    """Return the status counts per method, and the rows that are not optimal."""
    counts: dict[str, dict[str, int]] = {}
    others = []
    for r in rows:
        counts.setdefault(r['method'], {}).setdefault(r['status'], 0)
        counts[r['method']][r['status']] += 1
        if r['status'] != Status.OPTIMAL:
            others.append({k: r[k] for k in ('method', 'order', 'samples', 'repeat', 'seed',
                                             'status', 'reason')})
    return counts, others


def _definitions(confidence: float, mass_order: int) -> dict[str, str]:
    return {
        'converged': 'worst-case (vertex) design when bounded and optimal, else the '
                     'highest PC order',
        'within': '|v - v_conv| / |v_conv| <= tolerance',
        'pc': 'lowest order from which it and every higher order of the sweep are within',
        'mc_mean': 'smallest S from which, at it and every larger S, the mean over '
                   'optimal repeats is within',
        'mc_confidence': f'smallest S from which, at it and every larger S, at least '
                         f'{100 * confidence:g}% of the repeats are within (non-optimal '
                         'solves count as misses)',
        'size': 'lmi_size: (N+1)(2n+m) for PC of order N, S(2n+m) for MC',
        'ratio': 'MC lmi_size / PC lmi_size',
        'equal_mass': 'smallest S whose mean certified mass >= that of PC order '
                      f'{mass_order}; interpolated log-linearly in S',
    }


def _fmt(v: Any, spec: str = '.4g') -> str:
    return '-' if v is None else format(v, spec)


def format_headline(h: dict[str, Any]) -> str:
    """Return the headline as a few lines of text."""
    ref = h['converged']
    lines = []
    if ref['source'] is None:
        return 'headline: no optimal solve to converge to'
    lines.append(f'converged values ({ref["source"]}): ||P*|| = {ref["p_norm"]:.6g}, '
                 f'tr Y* = {ref["trace_y"]:.6g}')
    if ref.get('note'):
        lines.append(f'note: {ref["note"]}')
    for k, name in (('p_norm', '||P*||'), ('trace_y', 'tr Y*')):
        c = h[k]
        tol = f'{100 * c["tolerance"]:g}%'
        pc = (f'PC order {c["pc_order"]} (LMI size {c["pc_lmi_size"]})'
              if c['pc_order'] is not None else 'PC: not within the sweep')
        mean = (f'MC mean S = {c["mc_mean_samples"]} (size {c["mc_mean_lmi_size"]}, '
                f'{_fmt(c["ratio_mean"], ".3g")}x PC)' if c['mc_mean_samples'] is not None
                else 'MC mean: not within the sweep')
        conf = (f'MC at {100 * h["confidence"]:g}% S = {c["mc_confidence_samples"]} '
                f'(size {c["mc_confidence_lmi_size"]}, {_fmt(c["ratio_confidence"], ".3g")}x PC)'
                if c['mc_confidence_samples'] is not None else
                f'MC at {100 * h["confidence"]:g}%: not within the sweep')
        lines.append(f'within {tol} of the converged {name}: {pc}; {mean}; {conf}')
    m = h['equal_mass']
    if m is not None:
        if m['mc_samples'] is None:
            mc = 'no swept S reaches it in the mean'
        else:
            mc = (f'MC needs S = {m["mc_samples"]} (size {m["mc_lmi_size"]}, '
                  f'{_fmt(m["ratio"], ".3g")}x; interpolated S = '
                  f'{_fmt(m["mc_samples_interpolated"], ".3g")}) for a mean mass of '
                  f'{m["mc_certified_mass_mean"]:.4f}, with ||P*|| = '
                  f'{m["mc_p_norm_mean"]:.5g} ± {m["mc_p_norm_std"]:.2g} against PC '
                  f'{m["pc_p_norm"]:.5g}')
        lines.append(f'equal certified mass: PC order {m["pc_order"]} (size {m["pc_lmi_size"]}) '
                     f'certifies {m["pc_certified_mass"]:.4f}; {mc}')
    counts = '; '.join(f'{meth}: ' + ', '.join(f'{n} {s}' for s, n in sorted(c.items()))
                       for meth, c in h['status_counts'].items())
    lines.append(f'statuses: {counts}')
    for r in h['not_optimal'][:10]:
        what = (f'order {r["order"]}' if r['method'] == Method.PC else
                f'S = {r["samples"]} seed {r["seed"]}' if r['method'] == Method.MC else '')
        lines.append(f'  NOT optimal: {r["method"]} {what}: {r["status"]}: '
                     f'{(r["reason"] or "")[:160]}')
    if len(h['not_optimal']) > 10:
        lines.append(f'  ... and {len(h["not_optimal"]) - 10} more (see the CSV)')
    return '\n'.join(lines)
