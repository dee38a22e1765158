"""The paper's figure, reproduced: ||P*|| and tr Y* against problem size, PC against MC."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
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


#: Colours of PC, the MC mean, the MC confidence quantile and the worst case.
PC, MC, MCQ, WC = 'tab:blue', 'tab:orange', 'tab:red', 'k'
_MARK = {'ms': 4, 'lw': 1.5}
_LABEL_BOX = {'fc': 'white', 'ec': 'none', 'alpha': 0.75, 'pad': 1.0}


@dataclass(frozen=True)
class _Series:
    """What every panel draws: the PC orders, the MC sizes and the worst case of one sweep."""

    rows: list[dict[str, Any]]
    pc: list[dict[str, Any]]
    mc: list[dict[str, Any]]
    wc: dict[str, Any] | None
    head: dict[str, Any]
    reps: int

    @property
    def wc_ok(self) -> bool:
        """Return whether the worst-case design was solved."""
        return self.wc is not None and solve_ok(self.wc)

    @property
    def x_pc(self) -> list[int]:
        """Return the LMI sizes of the PC orders."""
        return [e['lmi_size'] for e in self.pc]

    @property
    def x_mc(self) -> np.ndarray:
        """Return the LMI sizes of the MC sample sizes."""
        return np.array([e['lmi_size'] for e in self.mc], dtype=float)

    @property
    def pc_label(self) -> str:
        """Return the legend label of the PC series."""
        return f'PC, orders {self.pc[0]["order"]}..{self.pc[-1]["order"]}' if self.pc else 'PC'

    def mc_errorbar(self, ax: Any, key: str, label: str) -> None:
        """Draw the MC mean ± std of ``key`` per sample size."""
        if self.mc:
            ax.errorbar(self.x_mc, [e[key]['mean'] for e in self.mc],
                        yerr=[e[key]['std'] for e in self.mc], color=MC, marker='s', capsize=3,
                        label=label, zorder=3, **_MARK)


def _series(rows: list[dict[str, Any]], head: dict[str, Any] | None) -> _Series:
    sizes = size_statistics(rows)
    pc = [e for e in sizes[Method.PC] if e['status'] == Status.OPTIMAL and e['p_norm'] is not None]
    mc = [e for e in sizes[Method.MC] if e['n_optimal']]
    reps = max((e['n'] for e in sizes[Method.MC]), default=0)
    return _Series(rows, pc, mc, sizes[Method.WORST_CASE],
                   head if head is not None else headline(rows), reps)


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
    from matplotlib.figure import Figure  # no pyplot: no GUI backend, no global state

    data = _series(list(rows), head)
    fig = Figure(figsize=(19, 11), dpi=100, layout='constrained')
    axs = fig.subplots(2, 3)
    ax_p, ax_y, ax_gap = axs[0]
    ax_t, ax_mass, ax_txt = axs[1]
    _value_panel(ax_p, data, 'p_norm', '.2f', '||P*||₂')
    ax_p.set_title("(1) ||P*|| against problem size: the seed paper's figure", fontsize=11)
    _value_panel(ax_y, data, 'trace_y', '.4f', 'tr Y*  (the objective, maximised)')
    ax_y.set_title('(2) tr Y* against problem size', fontsize=11)
    _gap_panel(ax_gap, data)
    _time_panel(ax_t, data)
    _mass_panel(ax_mass, data)
    _headline_panel(ax_txt, data.head)
    block = f'{2 * n + m}' if n is not None and m is not None else '(2n+m)'
    xlabel = (f'LMI size as the paper writes it:\n(N+1)·{block} rows for PC of order N, '
              f'S·{block} for MC with S samples')
    for ax in (ax_p, ax_y, ax_gap, ax_t, ax_mass):
        ax.set_xscale('log')
        ax.grid(True, which='both', alpha=0.3)
        ax.set_xlabel(xlabel, fontsize=8.5)
    fig.suptitle(title or 'Polynomial chaos against Monte-Carlo synthesis', fontsize=14)
    return save_png(fig, path)


def _value_panel(ax: Any, data: _Series, key: str, fmt: str, name: str) -> None:
    """Panels (1) and (2): ``key`` per LMI size, with the sizes the headline marks."""
    head, conf = data.head, data.head['confidence']
    if data.pc:
        ax.plot(data.x_pc, [e[key] for e in data.pc], color=PC, marker='o', label=data.pc_label,
                zorder=4, **_MARK)
    data.mc_errorbar(ax, key, f'MC, mean ± std over {data.reps} repeats per S')
    if data.wc_ok:
        ax.axhline(data.wc[key], color=WC, ls='--', lw=1.2,  # type: ignore[index]
                   label=f'worst-case (vertex) design: {format(data.wc[key], fmt)}')
    c = head[key]
    for xs, col, txt in ((c['pc_lmi_size'], PC, f'PC order {c["pc_order"]}'),
                         (c['mc_mean_lmi_size'], MC, f'MC mean S={c["mc_mean_samples"]}'),
                         (c['mc_confidence_lmi_size'], MCQ,
                          f'MC {100 * conf:g}% S={c["mc_confidence_samples"]}')):
        if xs is not None:
            ax.axvline(xs, color=col, ls='-.', lw=0.9, alpha=0.8)
            ax.annotate(f'{txt}: within {100 * c["tolerance"]:g}%', (xs, 0.55),
                        xycoords=('data', 'axes fraction'), rotation=90, ha='center',
                        va='center', fontsize=8, color=col, bbox=_LABEL_BOX)
    ax.set_ylabel(name)
    ax.legend(fontsize=8, loc='lower right' if key == 'p_norm' else 'upper right')


def _gap_panel(ax: Any, data: _Series) -> None:
    """Panel (3): the distance to the converged value, where the tolerances are judged."""
    head, conf, ref = data.head, data.head['confidence'], data.head['converged']
    for key, ls, name in (('p_norm', '-', '||P*||'), ('trace_y', '--', 'tr Y*')):
        if ref[key] is None:
            continue
        r0 = abs(ref[key])
        if data.pc:
            ax.plot(data.x_pc, [max(abs(e[key] - ref[key]) / r0, 1e-12) for e in data.pc],
                    color=PC, ls=ls, marker='o', ms=3, lw=1.2, label=f'{name}: PC')
        xs, mg, qg = _mc_gaps(data.rows, key, ref[key], conf)
        if xs:
            ax.plot(xs, np.maximum(mg, 1e-12), color=MC, ls=ls, marker='s', ms=3, lw=1.2,
                    label=f'{name}: MC mean')
            ax.plot(xs, np.maximum(qg, 1e-12), color=MCQ, ls=ls, marker='^', ms=3, lw=1.2,
                    label=f'{name}: MC, {100 * conf:g}% of repeats at or below')
        tol = head[key]['tolerance']
        ax.axhline(tol, color='0.35', ls=ls, lw=0.9)
        ax.annotate(f'{name} tolerance {100 * tol:g}%', (0.01, tol),
                    xycoords=('axes fraction', 'data'), ha='left', va='bottom', fontsize=8,
                    color='0.3')
    ax.set_yscale('log')
    ax.set_ylabel('|value − converged| / converged')
    src = {Method.WORST_CASE: 'the worst-case design', None: 'none'}.get(ref['source'],
                                                                          ref['source'])
    ax.set_title(f'(3) Distance to the converged value ({src})', fontsize=11)
    ax.legend(fontsize=7.5, loc='lower left', ncol=2)


def _time_panel(ax: Any, data: _Series) -> None:
    """Panel (4): what a solve costs, inside the solver and as a whole synthesis."""
    if data.pc:
        ax.plot(data.x_pc, [e['solve_time_s'] for e in data.pc], color=PC, marker='o',
                label='PC, inside the solver', **_MARK)
        ax.plot(data.x_pc, [e['wall_time_s'] for e in data.pc], color=PC, ls='--', lw=1,
                label='PC, whole synthesis (wall, with verification)')
    data.mc_errorbar(ax, 'solve_time_s', 'MC, inside the solver (mean ± std)')
    if data.mc:
        ax.plot(data.x_mc, [e['wall_time_s']['mean'] for e in data.mc], color=MC, ls='--', lw=1,
                label='MC, whole synthesis (wall, mean)')
    reduced = [r['reduce'] for r in data.rows if r['reduce'] is not None]
    note = ('hull reduction on: only the extreme points are imposed\n'
            '(exact), so the cost does not grow with N or S' if reduced and all(reduced) else
            'every node or sample imposed (no hull reduction)')
    ax.set_yscale('log')
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi * (hi / lo) ** 0.6)  # headroom for the legend
    ax.set_ylabel('time per solve [s]')
    ax.set_title('(4) Solve time', fontsize=11)
    ax.legend(fontsize=8, loc='upper center', ncol=2, title=note, title_fontsize=8)


def _mass_panel(ax: Any, data: _Series) -> None:
    """Panel (5): the certified mass, which explains the seed paper's figure."""
    if data.pc:
        ax.plot(data.x_pc, [1 - e['certified_mass'] for e in data.pc], color=PC, marker='o',
                label='PC of order N: the interval between its extreme Gauss nodes', **_MARK)
    if data.mc:
        ax.errorbar(data.x_mc, [1 - e['certified_mass']['mean'] for e in data.mc],
                    yerr=[e['certified_mass']['std'] for e in data.mc], color=MC, marker='s',
                    capsize=3, label='MC with S samples: the hull [min, max] of the '
                    'samples (mean ± std)', **_MARK)
    mh = data.head.get('equal_mass')
    if mh is not None and mh['mc_lmi_size'] is not None:
        y_pc, y_mc = 1 - mh['pc_certified_mass'], 1 - mh['mc_certified_mass_mean']
        ax.plot([mh['pc_lmi_size'], mh['mc_lmi_size']], [y_pc, y_mc], color='0.3', ls=':',
                lw=1.2)
        ax.annotate(
            f'equal mass: PC order {mh["pc_order"]} (size {mh["pc_lmi_size"]})\n'
            f'≈ MC S = {mh["mc_samples"]} (size {mh["mc_lmi_size"]}, {mh["ratio"]:.3g}x);\n'
            f'||P*|| {mh["pc_p_norm"]:.1f} against {mh["mc_p_norm_mean"]:.1f} '
            f'± {mh["mc_p_norm_std"]:.1f}', xy=(mh['pc_lmi_size'], y_pc), xytext=(0.97, 0.93),
            textcoords='axes fraction', ha='right', va='top', fontsize=8,
            arrowprops={'arrowstyle': '->', 'color': '0.3', 'lw': 0.8})
    ax.set_yscale('log')
    ax.set_ylabel('1 − certified mass  (probability left out)')
    lo, hi = ax.get_ylim()
    ticks = [t for t in (0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001, 5e-4, 2e-4, 1e-4)
             if lo <= t <= hi]
    sec = ax.secondary_yaxis('right')
    sec.set_yticks(ticks, labels=[f'{1 - t:g}' for t in ticks], fontsize=8)
    sec.set_ylabel('certified mass')
    ax.set_title('(5) Why: each design certifies exactly the hull of its points', fontsize=11)
    ax.text(0.02, 0.03, 'PC or MC is the worst-case design on the hull of its LMI points\n'
            '(docs/numerics.md §7): how far its extreme points reach counts,\nnot how many '
            'there are. The worst case certifies mass 1.', transform=ax.transAxes,
            fontsize=8, va='bottom', color='0.25')
    ax.legend(fontsize=8, loc='lower left', bbox_to_anchor=(0.0, 0.13))


def _headline_panel(ax: Any, head: dict[str, Any]) -> None:
    """Panel (6): the headline, as printed, with its definitions."""
    import textwrap

    conf = head['confidence']
    ax.axis('off')
    text = '\n'.join(textwrap.fill(line, 64, subsequent_indent='    ')
                     for line in format_headline(head).splitlines())
    ax.text(0.0, 1.0, text, transform=ax.transAxes, va='top', ha='left', fontsize=9,
            family='monospace')
    d = head['definitions']
    defs = (f'within: {d["within"]}. PC: {d["pc"]}. MC mean: {d["mc_mean"]}. '
            f'MC at {100 * conf:g}%: {d["mc_confidence"]}. Size: {d["size"]}.')
    ax.text(0.0, 0.0, textwrap.fill(defs, 90), transform=ax.transAxes, va='bottom',
            ha='left', fontsize=7.5, color='0.3')
    ax.set_title('(6) Problem size each method needs', fontsize=11)
