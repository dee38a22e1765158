"""The paper's figure, reproduced: ||P*|| and tr Y* against problem size, PC against MC."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from pc_robust_ros.core.names import Method, Status
from pc_robust_ros.sweep.headline import format_headline, headline, size_statistics, solve_ok

from .png import save_png

__all__ = ['plot_figure', 'FIGURE_NAME']


FIGURE_NAME = 'figure.png'


def _mc_gaps(rows: list[dict[str, Any]], key: str, ref: float, q: float
             ) -> tuple[list[float], list[float], list[float]]:
    """Return, per MC size, the lmi_size, the mean's gap and the q-quantile of the gaps."""
    xs, mean_gap, q_gap = [], [], []
    for S in sorted({r['samples'] for r in rows if r['method'] == Method.MC}):
        grp = [r for r in rows if r['method'] == Method.MC and r['samples'] == S]
        v = np.array([r[key] for r in grp if solve_ok(r) and r[key] is not None], dtype=float)
        if not v.size:
            continue
        xs.append(max(r['lmi_size'] or 0 for r in grp))
        mean_gap.append(abs(float(v.mean()) - ref) / abs(ref))
        q_gap.append(float(np.quantile(np.abs(v - ref) / abs(ref), q)))
    return xs, mean_gap, q_gap


def plot_figure(rows: Iterable[dict[str, Any]], path: str | Path, *, title: str = '',
                n: int | None = None, m: int | None = None,
                head: dict[str, Any] | None = None) -> Path:
    """Draw the seed paper's figure with its companions and save it as a PNG.

    Panels, all against the LMI size: (1) ||P*||, the seed paper's figure (PC
    one point per order, MC mean ± std over repeats, the worst-case design as
    a horizontal line); (2) tr Y* likewise; (3) the relative distance of both
    to the converged value, where the headline's tolerances are judged; (4) the
    solve time; (5) the certified mass, which explains (1); (6) the headline.

    Parameters
    ----------
    rows
        Rows of the log (one sweep).
    path
        The PNG file (written atomically).
    title
        Figure title (name the model).
    n, m
        States and inputs, for the axis label ``(2n+m)``.
    head
        The :func:`headline` of the rows (computed when None).

    Returns
    -------
    Path
        The file written.
    """
    import textwrap

    from matplotlib.figure import Figure  # no pyplot: no GUI backend, no global state

    rows = list(rows)
    sizes = size_statistics(rows)
    wc = sizes[Method.WORST_CASE]
    wc_ok = wc is not None and solve_ok(wc)
    pc = [e for e in sizes[Method.PC] if e['status'] == Status.OPTIMAL and e['p_norm'] is not None]
    mc = [e for e in sizes[Method.MC] if e['n_optimal']]
    head = head if head is not None else headline(rows)
    conf = head['confidence']
    ref = head['converged']
    block = f'{2 * n + m}' if n is not None and m is not None else '(2n+m)'
    xlabel = (f'LMI size as the paper writes it:\n(N+1)·{block} rows for PC of order N, '
              f'S·{block} for MC with S samples')
    PC, MC, MCQ, WC = 'tab:blue', 'tab:orange', 'tab:red', 'k'
    pc_label = f'PC, orders {pc[0]["order"]}..{pc[-1]["order"]}' if pc else 'PC'
    reps = max((e['n'] for e in sizes[Method.MC]), default=0)
    x_pc = [e['lmi_size'] for e in pc]
    x_mc = np.array([e['lmi_size'] for e in mc], dtype=float)
    mark = {'ms': 4, 'lw': 1.5}
    label_box = {'fc': 'white', 'ec': 'none', 'alpha': 0.75, 'pad': 1.0}

    fig = Figure(figsize=(19, 11), dpi=100, layout='constrained')
    axs = fig.subplots(2, 3)
    ax_p, ax_y, ax_gap = axs[0]
    ax_t, ax_mass, ax_txt = axs[1]

    def mc_errorbar(ax: Any, key: str, label: str) -> None:
        if mc:
            ax.errorbar(x_mc, [e[key]['mean'] for e in mc], yerr=[e[key]['std'] for e in mc],
                        color=MC, marker='s', capsize=3, label=label, zorder=3, **mark)

    def value_panel(ax: Any, key: str, fmt: str, name: str) -> None:
        if pc:
            ax.plot(x_pc, [e[key] for e in pc], color=PC, marker='o', label=pc_label, zorder=4,
                    **mark)
        mc_errorbar(ax, key, f'MC, mean ± std over {reps} repeats per S')
        if wc_ok:
            ax.axhline(wc[key], color=WC, ls='--', lw=1.2,
                       label=f'worst-case (vertex) design: {format(wc[key], fmt)}')
        c = head[key]
        for xs, col, txt in ((c['pc_lmi_size'], PC, f'PC order {c["pc_order"]}'),
                             (c['mc_mean_lmi_size'], MC, f'MC mean S={c["mc_mean_samples"]}'),
                             (c['mc_confidence_lmi_size'], MCQ,
                              f'MC {100 * conf:g}% S={c["mc_confidence_samples"]}')):
            if xs is not None:
                ax.axvline(xs, color=col, ls='-.', lw=0.9, alpha=0.8)
                ax.annotate(f'{txt}: within {100 * c["tolerance"]:g}%', (xs, 0.55),
                            xycoords=('data', 'axes fraction'), rotation=90, ha='center',
                            va='center', fontsize=8, color=col, bbox=label_box)
        ax.set_ylabel(name)
        ax.legend(fontsize=8, loc='lower right' if key == 'p_norm' else 'upper right')

    value_panel(ax_p, 'p_norm', '.2f', '||P*||₂')
    ax_p.set_title("(1) ||P*|| against problem size: the seed paper's figure", fontsize=11)
    value_panel(ax_y, 'trace_y', '.4f', 'tr Y*  (the objective, maximised)')
    ax_y.set_title('(2) tr Y* against problem size', fontsize=11)

    # (3) Distance to the converged value, where the headline's tolerances are judged.
    for key, ls, name in (('p_norm', '-', '||P*||'), ('trace_y', '--', 'tr Y*')):
        if ref[key] is None:
            continue
        r0 = abs(ref[key])
        if pc:
            ax_gap.plot(x_pc, [max(abs(e[key] - ref[key]) / r0, 1e-12) for e in pc], color=PC,
                        ls=ls, marker='o', ms=3, lw=1.2, label=f'{name}: PC')
        xs, mg, qg = _mc_gaps(rows, key, ref[key], conf)
        if xs:
            ax_gap.plot(xs, np.maximum(mg, 1e-12), color=MC, ls=ls, marker='s', ms=3, lw=1.2,
                        label=f'{name}: MC mean')
            ax_gap.plot(xs, np.maximum(qg, 1e-12), color=MCQ, ls=ls, marker='^', ms=3, lw=1.2,
                        label=f'{name}: MC, {100 * conf:g}% of repeats at or below')
        tol = head[key]['tolerance']
        ax_gap.axhline(tol, color='0.35', ls=ls, lw=0.9)
        ax_gap.annotate(f'{name} tolerance {100 * tol:g}%', (0.01, tol),
                        xycoords=('axes fraction', 'data'), ha='left', va='bottom', fontsize=8,
                        color='0.3')
    ax_gap.set_yscale('log')
    ax_gap.set_ylabel('|value − converged| / converged')
    src = {Method.WORST_CASE: 'the worst-case design', None: 'none'}.get(ref['source'],
                                                                          ref['source'])
    ax_gap.set_title(f'(3) Distance to the converged value ({src})', fontsize=11)
    ax_gap.legend(fontsize=7.5, loc='lower left', ncol=2)

    # (4) What a solve costs.
    if pc:
        ax_t.plot(x_pc, [e['solve_time_s'] for e in pc], color=PC, marker='o',
                  label='PC, inside the solver', **mark)
        ax_t.plot(x_pc, [e['wall_time_s'] for e in pc], color=PC, ls='--', lw=1,
                  label='PC, whole synthesis (wall, with verification)')
    mc_errorbar(ax_t, 'solve_time_s', 'MC, inside the solver (mean ± std)')
    if mc:
        ax_t.plot(x_mc, [e['wall_time_s']['mean'] for e in mc], color=MC, ls='--', lw=1,
                  label='MC, whole synthesis (wall, mean)')
    reduced = [r['reduce'] for r in rows if r['reduce'] is not None]
    note = ('hull reduction on: only the extreme points are imposed\n'
            '(exact), so the cost does not grow with N or S' if reduced and all(reduced) else
            'every node or sample imposed (no hull reduction)')
    ax_t.set_yscale('log')
    lo, hi = ax_t.get_ylim()
    ax_t.set_ylim(lo, hi * (hi / lo) ** 0.6)  # headroom for the legend
    ax_t.set_ylabel('time per solve [s]')
    ax_t.set_title('(4) Solve time', fontsize=11)
    ax_t.legend(fontsize=8, loc='upper center', ncol=2, title=note, title_fontsize=8)

    # (5) The explanation of the seed's figure.
    if pc:
        ax_mass.plot(x_pc, [1 - e['certified_mass'] for e in pc], color=PC, marker='o',
                     label='PC of order N: the interval between its extreme Gauss nodes', **mark)
    if mc:
        ax_mass.errorbar(x_mc, [1 - e['certified_mass']['mean'] for e in mc],
                         yerr=[e['certified_mass']['std'] for e in mc], color=MC, marker='s',
                         capsize=3, label='MC with S samples: the hull [min, max] of the '
                         'samples (mean ± std)', **mark)
    mh = head.get('equal_mass')
    if mh is not None and mh['mc_lmi_size'] is not None:
        y_pc, y_mc = 1 - mh['pc_certified_mass'], 1 - mh['mc_certified_mass_mean']
        ax_mass.plot([mh['pc_lmi_size'], mh['mc_lmi_size']], [y_pc, y_mc], color='0.3', ls=':',
                     lw=1.2)
        ax_mass.annotate(
            f'equal mass: PC order {mh["pc_order"]} (size {mh["pc_lmi_size"]})\n'
            f'≈ MC S = {mh["mc_samples"]} (size {mh["mc_lmi_size"]}, {mh["ratio"]:.3g}x);\n'
            f'||P*|| {mh["pc_p_norm"]:.1f} against {mh["mc_p_norm_mean"]:.1f} '
            f'± {mh["mc_p_norm_std"]:.1f}', xy=(mh['pc_lmi_size'], y_pc), xytext=(0.97, 0.93),
            textcoords='axes fraction', ha='right', va='top', fontsize=8,
            arrowprops={'arrowstyle': '->', 'color': '0.3', 'lw': 0.8})
    ax_mass.set_yscale('log')
    ax_mass.set_ylabel('1 − certified mass  (probability left out)')
    lo, hi = ax_mass.get_ylim()
    ticks = [t for t in (0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001, 5e-4, 2e-4, 1e-4)
             if lo <= t <= hi]
    sec = ax_mass.secondary_yaxis('right')
    sec.set_yticks(ticks, labels=[f'{1 - t:g}' for t in ticks], fontsize=8)
    sec.set_ylabel('certified mass')
    ax_mass.set_title('(5) Why: each design certifies exactly the hull of its points',
                      fontsize=11)
    ax_mass.text(0.02, 0.03, 'PC or MC is the worst-case design on the hull of its LMI points\n'
                 '(docs/numerics.md §7): how far its extreme points reach counts,\nnot how many '
                 'there are. The worst case certifies mass 1.', transform=ax_mass.transAxes,
                 fontsize=8, va='bottom', color='0.25')
    ax_mass.legend(fontsize=8, loc='lower left', bbox_to_anchor=(0.0, 0.13))

    # (6) The headline, as printed.
    ax_txt.axis('off')
    text = '\n'.join(textwrap.fill(line, 64, subsequent_indent='    ')
                     for line in format_headline(head).splitlines())
    ax_txt.text(0.0, 1.0, text, transform=ax_txt.transAxes, va='top', ha='left', fontsize=9,
                family='monospace')
    d = head['definitions']
    defs = (f'within: {d["within"]}. PC: {d["pc"]}. MC mean: {d["mc_mean"]}. '
            f'MC at {100 * conf:g}%: {d["mc_confidence"]}. Size: {d["size"]}.')
    ax_txt.text(0.0, 0.0, textwrap.fill(defs, 90), transform=ax_txt.transAxes, va='bottom',
                ha='left', fontsize=7.5, color='0.3')
    ax_txt.set_title('(6) Problem size each method needs', fontsize=11)

    for ax in (ax_p, ax_y, ax_gap, ax_t, ax_mass):
        ax.set_xscale('log')
        ax.grid(True, which='both', alpha=0.3)
        ax.set_xlabel(xlabel, fontsize=8.5)
    fig.suptitle(title or 'Polynomial chaos against Monte-Carlo synthesis', fontsize=14)
    return save_png(fig, path)
