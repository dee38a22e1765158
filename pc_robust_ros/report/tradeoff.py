"""The cost-risk curve's files: a CSV of every design and a PNG of both objectives."""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pc_robust_ros.analysis.tradeoff import SERIES, TRADEOFF_COLUMNS

from .png import save_png

__all__ = ['write_tradeoff_csv', 'plot_tradeoff', 'CSV_NAME', 'PNG_NAME']

CSV_NAME = 'tradeoff.csv'
PNG_NAME = 'tradeoff.png'

_STYLE = {
    'coverage': dict(color='tab:green', marker='o', ls='-', label='coverage design (box of '
                     'mass 1 - ε)'),
    'pc': dict(color='tab:blue', marker='.', ls=':', label='PC by order, at its hull mass'),
    'mc_a_priori': dict(color='tab:orange', marker='s', ls='--', mfc='none',
                        label='MC, S from the a-priori bound'),
    'mc_wait_and_judge': dict(color='tab:red', marker='^', ls='--', mfc='none',
                              label='MC, S from wait and judge'),
}


def write_tradeoff_csv(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str]) -> Path:
    """Write the rows (:data:`TRADEOFF_COLUMNS`) as CSV, atomically; return the path."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=TRADEOFF_COLUMNS, lineterminator='\n')
    w.writeheader()
    for r in rows:
        w.writerow({k: ('' if v is None else json.dumps(v) if isinstance(v, list) else
                        repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + '.tmp')
    tmp.write_text(buf.getvalue())
    os.replace(tmp, out)
    return out


def plot_tradeoff(rows: Sequence[dict[str, Any]], path: str | os.PathLike[str],
                  title: str = '') -> Path:
    """Plot tr Y (max tr Y) and tr P (min tr P) against ε, one column per density.

    Where the support is bounded every curve ends at the worst case, so the plot shows
    how much less conservative than it each design is (in %, log scale); otherwise
    the objective itself.
    """
    from matplotlib.figure import Figure

    densities = list(dict.fromkeys(r['density'] for r in rows))
    fig = Figure(figsize=(6.2 * len(densities), 8.5), layout='constrained')
    axes = fig.subplots(2, len(densities), squeeze=False)
    for col, density in enumerate(densities):
        for row, (objective, key, what) in enumerate((
                ('trace_y', 'trace_y', 'tr Y (max tr Y)'),
                ('trace_p', 'trace_p', 'tr P (min tr P)'))):
            ax = axes[row][col]
            mine = [r for r in rows if r['density'] == density and r['objective'] == objective
                    and r['status'] == 'optimal' and r[key] is not None]
            wc = [r[key] for r in mine if r['series'] == 'worst_case']
            ref = wc[0] if wc else None
            sign = 1.0 if key == 'trace_y' else -1.0

            def y(value: float, ref: float | None = ref, sign: float = sign) -> float:
                # Less conservative than the worst case: tr Y above it, tr P below it.
                return value if ref is None else 100.0 * sign * (value - ref) / abs(ref)

            for series in SERIES[:-1]:
                pts = sorted(((r['epsilon'], y(r[key]), r) for r in mine
                              if r['series'] == series and r['epsilon'] and
                              1e-4 * 0.8 <= r['epsilon'] <= 0.3 / 0.8), key=lambda t: t[0])
                if ref is not None:
                    pts = [p for p in pts if p[1] > 0]
                if not pts:
                    continue
                ax.plot([p[0] for p in pts], [p[1] for p in pts], ms=5, lw=1.2,
                        **_STYLE[series])
                if series == 'pc':
                    for eps, value, r in pts[::max(1, len(pts) // 8)]:
                        ax.annotate(str(r['order']), (eps, value), fontsize=7,
                                    color='tab:blue', xytext=(2, -9),
                                    textcoords='offset points')
            head = f'{title}, d ~ {density}' if density else title
            if ref is None:
                ax.set_ylabel(f'best certified {what}')
            else:
                ax.set_yscale('log')
                ax.set_ylabel(f'best certified {what}: % {"above" if sign > 0 else "below"} '
                              'the worst case')
                head += f' (worst case {ref:.6g})'
            ax.set_title(head, fontsize=10)
            ax.set_xscale('log')
            ax.set_xlim(0.4, 0.7e-4)  # more coverage to the right
            ax.set_xlabel('ε: probability not covered (MC: of a violation, at confidence '
                          '1 - β)')
            ax.grid(True, which='both', alpha=0.3)
            ax.legend(fontsize=8, loc='upper right' if key == 'trace_y' or ref is not None
                      else 'lower right')
    return save_png(fig, path)
