"""The comparison's plots (matplotlib, no pyplot): E‖x‖² and its bounds, cost, eigenvalues, mass."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pc_robust_ros.analysis.comparison import Comparison, DesignResult
from pc_robust_ros.analysis.metrics import quantile
from pc_robust_ros.core.model import UncertainModel
from pc_robust_ros.core.names import Method
from pc_robust_ros.core.pc import gauss_rule

from .png import save_png

__all__ = ['plot_comparison', 'PLOT_NAMES']

FloatArray = NDArray[np.float64]


#: The PNG files of :func:`plot_comparison`, by plot.
PLOT_NAMES = {
    'mean_square': 'mean_square.png',
    'cost': 'cost.png',
    'eigenvalues': 'eigenvalues.png',
    'certified_mass': 'certified_mass.png',
}


_METHOD_COLORS = {Method.PC: 'tab:blue', Method.MC: 'tab:orange', Method.WORST_CASE: '0.15'}


_OTHER_COLORS = ('tab:red', 'tab:green', 'tab:purple', 'tab:brown', 'tab:pink', 'tab:olive',
                 'tab:cyan', 'tab:gray')


def _colors(designs: Sequence[DesignResult]) -> list[str]:
    used: set[str] = set()
    out = []
    others = iter(_OTHER_COLORS * (1 + len(designs) // len(_OTHER_COLORS)))
    for d in designs:
        y = d.summary.synthesis
        c = _METHOD_COLORS.get(str(None if y is None else y.method))
        if c is None or c in used:
            c = next(x for x in others if x not in used)
        used.add(c)
        out.append(c)
    return out


def _sample_time(d: DesignResult) -> float:
    """Return the period a design's gain ran at (0: continuous)."""
    c = d.summary.controller
    return (c.sample_time if c is not None else None) or 0.0


def _title(comp: Comparison, what: str) -> str:
    hashes = ', '.join(comp.model_hashes) or 'unknown'
    return f'{what}: model {hashes}'


def _plot_mean_square(comp: Comparison, colors: list[str], path: Path) -> Path | None:
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    drawn = [(d, c) for d, c in zip(comp.designs, colors, strict=True)
             if d.t is not None and d.mean_square is not None]
    if not drawn:
        return None
    fig = Figure(figsize=(13, 6.2), layout='constrained')
    ax = fig.add_subplot()
    handles = []
    for i, (d, c) in enumerate(drawn):
        # Later curves thinner, so that designs that coincide still show every colour.
        lw = max(3.0 - 0.5 * i, 1.2)
        ax.plot(d.t, d.mean_square, color=c, lw=lw)
        text = [f'{d.label} ({d.data.samples} plants'
                + (', cut off)' if d.data.truncated else ')')]
        fit = d.summary.decay
        if fit and fit.rate is not None:
            tt = np.linspace(fit.t_start, fit.t_end, 20)
            ax.plot(tt, np.exp(fit.intercept - fit.rate * tt), color=c, ls=':', lw=2.5)
            text.append(f'fitted rate {fit.rate:.3g} /s')
        if d.bound is not None:
            cert = d.summary.certificate
            ax.plot(d.t, d.bound, color=c, ls='--', lw=1.4)
            text.append(f'α = {cert.alpha:.3g} /s, κ(P) = {cert.kappa:.2g}')
        handles.append(Line2D([], [], color=c, lw=lw, label='\n   '.join(text)))
    ax.set_yscale('log')
    ax.set_xlabel('time t [s]')
    ax.set_ylabel('E‖x‖², mean over the sample plants [squared state units]')
    ax.grid(True, which='both', alpha=0.3)
    styles = [Line2D([], [], color='0.4', lw=2, label='E‖x‖² of the run'),
              Line2D([], [], color='0.4', lw=1.4, ls='--',
                     label='bound κ(P) E‖x0‖² e^(−αt)\n(report\'s P and α)'),
              Line2D([], [], color='0.4', lw=2.5, ls=':',
                     label=f'least-squares fit of log E‖x‖²\n(last {100 * comp.tail:g}% '
                           'of the horizon)')]
    blank = Line2D([], [], color='none', label=' ')
    # One legend (constrained layout makes room for one): the designs, then the line styles.
    ax.legend(handles=[*handles, blank, *styles], fontsize=8, loc='upper left',
              bbox_to_anchor=(1.01, 1), title='design (colour) and curve (style)',
              title_fontsize=9, labelspacing=0.8)
    fig.suptitle(_title(comp, 'Mean-square state and its EMS bound'))
    ax.set_title('A bound holds for the plants whose Δ lies in its design\'s certified region '
                 '(see report.md), not necessarily for every plant.', fontsize=8, color='0.3')
    return save_png(fig, path, dpi=110)


def _cost_panel(ax: Any, drawn: list[tuple[DesignResult, str]], title: str) -> None:
    vals = np.concatenate([d.cost[np.isfinite(d.cost) & (d.cost > 0)] for d, _ in drawn])
    lo, hi = float(vals.min()), float(vals.max())
    if hi <= lo:
        lo, hi = lo / 1.5, hi * 1.5
    bins = np.geomspace(lo, hi, 50)
    for d, c in drawn:
        fin = d.cost[np.isfinite(d.cost)]
        n_inf = int((~np.isfinite(d.cost)).sum())
        extra = f', {n_inf} diverged (inf) not shown' if n_inf else ''
        mean = d.summary.cost.mean
        mean_txt = f', mean {mean:.4g}' if mean is not None and math.isfinite(mean) else ''
        ax.hist(fin, bins=bins, histtype='step', lw=1.8, color=c,
                label=f'{d.label} ({fin.size} plants{extra}{mean_txt})')
        if mean_txt:
            ax.axvline(mean, color=c, ls='--', lw=1.2)
    ax.set_xscale('log')
    ax.set_ylabel('number of plants')
    ax.grid(True, which='both', alpha=0.3)
    ax.set_title(title, fontsize=10)


def _plot_cost(comp: Comparison, colors: list[str], path: Path) -> Path | None:
    from matplotlib.figure import Figure

    drawn = [(d, c) for d, c in zip(comp.designs, colors, strict=True) if d.cost is not None
             and np.any(np.isfinite(d.cost) & (d.cost > 0))]
    if not drawn:
        return None
    # A destabilising gain costs orders of magnitude more and would squeeze the others
    # into a few bins: they get a second panel of their own.
    med = {d.label: quantile(d.cost, 0.5) for d, _ in drawn}
    best = min(med.values())
    near = [(d, c) for d, c in drawn if med[d.label] <= 10 * best]
    zoom = len(near) < len(drawn)
    fig = Figure(figsize=(13, 9 if zoom else 5.5), layout='constrained')
    axes = fig.subplots(2 if zoom else 1, 1, squeeze=False)[:, 0]
    T = {round(d.summary.horizon_s, 9) for d, _ in drawn}
    horizon = f'T = {T.pop():g} s' if len(T) == 1 else 'T = each run\'s horizon'
    _cost_panel(axes[0], drawn, 'All designs (dashed: mean)')
    if zoom:
        _cost_panel(axes[1], near, 'The designs within 10x of the lowest median cost')
    for ax in axes:
        ax.set_xlabel(f'cost per plant ∫₀ᵀ xᵀQx + uᵀRu dt ({horizon}) [cost units]')
        ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.01, 1))
    fig.suptitle(_title(comp, 'Empirical cost of the sample plants'))
    return save_png(fig, path, dpi=110)


def _plot_eigenvalues(comp: Comparison, colors: list[str], path: Path) -> Path | None:
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    drawn = [(d, c) for d, c in zip(comp.designs, colors, strict=True)
             if d.max_real_eig is not None]
    if not drawn:
        return None
    # One row per design, each on its own scale: the designs' margins differ by far
    # less than a destabilising gain's distance from them.
    one_d = all(d.data.deltas is not None and d.data.deltas.shape[1] == 1 for d, _ in drawn)
    cols = 2 if one_d else 1
    fig = Figure(figsize=(12 if one_d else 8, 1.3 + 2.1 * len(drawn)), layout='constrained')
    axes = fig.subplots(len(drawn), cols, squeeze=False)
    name = next((d.data.model.names[0] for d, _ in drawn if d.data.model is not None), 'Δ')
    sampled = any(_sample_time(d) for d, _ in drawn)
    for i, (d, c) in enumerate(drawn):
        mre = d.max_real_eig
        stability = d.summary.stability
        ax = axes[i, 0]
        ax.hist(mre, bins=30, color=c, alpha=0.75)
        ax.xaxis.set_major_locator(MaxNLocator(7))
        lo, hi = float(mre.min()), float(mre.max())
        pad = max(0.05 * (hi - lo), 1e-6 * max(abs(lo), abs(hi), 1.0))
        if lo - 3 * pad <= 0 <= hi + 3 * pad:
            ax.axvline(0, color='k', ls='--', lw=1, label='stability boundary')
            ax.legend(fontsize=7, loc='upper left')
        T = _sample_time(d)
        what = f'ln ρ / T (ZOH T={T:g} s)' if T else 'max Re λ'
        ax.set_title(f'{d.label}: {100 * stability.stable_fraction:.1f}% of {mre.size} plants '
                     f'stable; {what} in [{lo:.4g}, {hi:.4g}]', fontsize=9, color=c)
        ax.set_ylabel('plants')
        ax.grid(True, alpha=0.3)
        if i == len(drawn) - 1:
            ax.set_xlabel('max Re λ(A(Δ_s) + B(Δ_s)K) of a plant [1/s]' if not sampled else
                          'max Re λ(A(Δ_s) + B(Δ_s)K), or ln ρ(Φ_T + Γ_T K) / T when sampled, '
                          'of a plant [1/s]')
        if one_d:
            ax2 = axes[i, 1]
            delta = d.data.deltas[:, 0]
            order = np.argsort(delta)
            ax2.plot(delta[order], mre[order], color=c, lw=1.5, marker='.', ms=3)
            cert = d.summary.certificate
            region = cert.certified_region if cert else None
            try:
                blo, bhi = (float(b) for b in region.bounds[0])  # type: ignore[union-attr]
            except (AttributeError, TypeError, ValueError, IndexError):
                pass
            else:
                ax2.axvspan(blo, bhi, color=c, alpha=0.08, label='certified interval')
                ax2.legend(fontsize=7, loc='best')
            if lo - 3 * pad <= 0 <= hi + 3 * pad:
                ax2.axhline(0, color='k', ls='--', lw=1)
            ax2.set_ylabel('ln ρ / T [1/s]' if T else 'max Re λ [1/s]')
            ax2.grid(True, alpha=0.3)
            ax2.set_title(f'{d.label}: against the plant\'s parameter {name}', fontsize=9,
                          color=c)
            if i == len(drawn) - 1:
                ax2.set_xlabel(f'parameter {name} of the plant')
    fig.suptitle(_title(comp, 'Largest real part of the closed-loop eigenvalues (< 0: stable)'
                        + ('; of a sampled loop, ln ρ / T' if sampled else '')))
    return save_png(fig, path, dpi=110)


def _mass_references(model: UncertainModel) -> list[tuple[str, FloatArray, FloatArray, str]]:
    """Return reference curves of the certified mass for one affine parameter (docs/numerics.md).

    PC order N certifies the interval of its extreme Gauss nodes; MC with S samples
    certifies [min, max] of the samples, of expected mass (S − 1)/(S + 1).
    """
    if model.d != 1 or not model.affine:
        return []
    dens = model.parameters[0].density
    rows = 2 * model.n + model.m
    orders = np.arange(1, 41)
    mass = []
    for N in orders:
        nodes, _ = gauss_rule(dens, int(N) + 1)
        mass.append(float(dens.cdf(nodes[-1]) - dens.cdf(nodes[0])))
    S = np.unique(np.geomspace(2, 5000, 60).astype(int))
    return [('PC of order N: mass of [λ_min, λ_max]', (orders + 1) * rows, np.array(mass),
             'tab:blue'),
            ('MC with S samples: expected mass (S−1)/(S+1)', S * rows, (S - 1) / (S + 1),
             'tab:orange')]


def _plot_mass(comp: Comparison, colors: list[str], path: Path) -> Path | None:
    from matplotlib.figure import Figure

    def number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    drawn = [(d, c) for d, c in zip(comp.designs, colors, strict=True)
             if d.summary.synthesis and number(d.summary.synthesis.certified_mass)
             and number(d.summary.synthesis.lmi_size) and d.summary.synthesis.lmi_size > 0]
    if not drawn:
        return None
    fig = Figure(figsize=(9, 5.5), layout='constrained')
    ax = fig.add_subplot()
    model = next((d.data.model for d, _ in drawn if d.data.model is not None), None)
    if model is not None:
        for lab, x, y, c in _mass_references(model):
            ax.plot(x, y, color=c, lw=1, alpha=0.45, label=lab)
    markers = {Method.PC: 'o', Method.MC: 's', Method.WORST_CASE: 'D'}
    names: dict[tuple[int, float], tuple[list[str], str]] = {}
    for d, c in drawn:
        y = d.summary.synthesis
        ax.scatter([y.lmi_size], [y.certified_mass], s=70, color=c, zorder=3,
                   marker=markers.get(y.method, '^'), edgecolors='k',
                   label=f'{d.label}: mass {y.certified_mass:.4f}, {y.lmi_size} rows')
        key = (int(y.lmi_size), round(float(y.certified_mass), 9))
        names.setdefault(key, ([], c))[0].append(d.label)
    for (x, y), (labels, c) in names.items():  # one annotation per point
        ax.annotate(', '.join(labels), (x, y), xytext=(6, -12), textcoords='offset points',
                    fontsize=8, color=c)
    ax.set_xscale('log')
    ax.set_xlabel('problem size: LMI rows as the paper writes it: (N+1)(2n+m) for PC of order '
                  'N, S(2n+m) for MC,\n(number of box vertices)(2n+m) for the worst case')
    ax.set_ylabel('certified mass: P(Δ in the certified region)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8, loc='lower right')
    ax.set_title(_title(comp, 'Certified mass against problem size'))
    return save_png(fig, path, dpi=110)


def plot_comparison(comp: Comparison, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Draw the comparison's plots as PNG files in ``out_dir`` (see :data:`PLOT_NAMES`).

    ``E‖x‖²`` against t (log scale, bounds dashed in the design's colour, fits dotted),
    the cost histogram, the distribution of the largest closed-loop real part per
    design, and the certified mass against problem size for the designs with a
    report. A plot without data is skipped.

    Returns
    -------
    dict
        Plot name -> the PNG written.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    colors = _colors(comp.designs)
    files = {}
    for key, fn in (('mean_square', _plot_mean_square), ('cost', _plot_cost),
                    ('eigenvalues', _plot_eigenvalues), ('certified_mass', _plot_mass)):
        p = fn(comp, colors, out / PLOT_NAMES[key])
        if p is not None:
            files[key] = p
    return files
