"""The files of a comparison: ``compare.json``, ``compare.csv``, ``report.md`` and the plots."""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pc_robust_ros.analysis.comparison import Comparison, DesignResult
from pc_robust_ros.core.result import to_jsonable

from .compare_plots import PLOT_NAMES, plot_comparison
from .tables import CSV_COLUMNS, csv_rows, md_table, tables

__all__ = ['write_outputs', 'JSON_NAME', 'CSV_NAME', 'REPORT_NAME']


JSON_NAME = 'compare.json'


CSV_NAME = 'compare.csv'


REPORT_NAME = 'report.md'


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(text)
    os.replace(tmp, path)


def _csv_text(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator='\n')
    w.writeheader()
    for r in rows:
        w.writerow({k: ('' if v is None else repr(v) if isinstance(v, float) else v)
                    for k, v in r.items()})
    return buf.getvalue()


def _sample_time(d: DesignResult) -> float:
    """Return the period a design's gain ran at (0: continuous)."""
    c = d.summary.controller
    return (c.sample_time if c is not None else None) or 0.0


def _report_md(comp: Comparison, plots: Mapping[str, Path], warnings: Sequence[str]) -> str:
    hashes = ', '.join(comp.model_hashes) or 'unknown'
    lines = [f'# Design comparison: model {hashes}', '']
    lines.append('| design | run | plants | dt [s] | steps read |')
    lines.append('|:---|:---|---:|---:|---:|')
    for d in comp.designs:
        s = d.summary
        lines.append(f'| {d.label} | `{s.path}` | {s.samples} | {s.dt} | '
                     f'{s.steps_read} of {s.steps_expected}'
                     f'{" (cut off)" if s.truncated else ""} |')
    lines.append('')
    crn = {True: 'yes: every run simulated the same model on the same Δ draws and initial '
                 'states.',
           False: '**no**: the runs differ in model, Δ draws or initial states (see the '
                  'warnings), so differences between designs mix with sampling noise.',
           None: 'unknown (a run lacks its Δ draws or initial states, or there is one run).'}
    lines += [f'Common random numbers: {crn[comp.common_random_numbers]}', '']
    if warnings:
        lines += ['## Warnings', '']
        lines += [f'- {w}' for w in warnings]
        lines.append('')
    for heading, title, head, rows in tables(comp):
        lines += [f'## {heading}', '', title, '', md_table(head, rows), '']
    lines += ['## Certificates', '']
    for d in comp.designs:
        c = d.summary.certificate
        lines.append(f'- **{d.label}**: ' + (c.statement if c else
                                              'no certificate (no report with P and α).'))
    lines += ['', 'The bound is the seed paper\'s EMS bound E‖x‖² ≤ κ(P) E‖x0‖² e^(−αt), '
              'κ(P) = λ_max(P)/λ_min(P). It is guaranteed for plants whose closed loop '
              'satisfies AᵀP + PA + αP ⪯ 0, which every Δ of the certified region does; a '
              'sample plant outside the region may break it, so the bound need not hold '
              'for the mean over all plants.', '']
    if any(_sample_time(d) for d in comp.designs):
        lines += ['For a gain sampled with zero-order hold at T, the rule is MᵀPM ⪯ e^(−αT)P '
                  'for the sampled loop M = Φ_T + Γ_T K, and the bound is guaranteed at the '
                  'samples t = jT (between them the held input may let ‖x‖ rise above it).',
                  '']
    lines += ['## Decay rate', '']
    for d in comp.designs:
        f = d.summary.decay
        if not f or f.rate is None:
            lines.append(f'- **{d.label}**: no fit (too few positive values of E‖x‖²).')
            continue
        alpha = f.certified_alpha
        vs = (f'; certified α = {alpha:.4g} /s ({"met" if f.exceeds_alpha else "NOT met"})'
              if alpha is not None else '')
        slow = (f'; slowest plant 2|{"ln ρ / T" if _sample_time(d) else "max Re λ"}| = '
                f'{f.slowest_plant_rate:.4g} /s'
                if f.slowest_plant_rate is not None else '')
        lines.append(f'- **{d.label}**: fitted rate {f.rate:.4g} /s, least squares on '
                     f'log E‖x‖² over t in [{f.t_start:g}, {f.t_end:g}] s '
                     f'({f.points} points, rms residual {f.rms_residual:.2g}){vs}{slow}.')
    lines.append('')
    if plots:
        lines += ['## Plots', '']
        captions = {'mean_square': 'E‖x‖² against time, with the certified bounds (dashed)',
                    'cost': 'Cost of the sample plants over the horizon',
                    'eigenvalues': 'Largest real part of the closed-loop eigenvalues',
                    'certified_mass': 'Certified mass against problem size'}
        for key, p in plots.items():
            lines += [f'![{captions[key]}]({p.name})', '']
    lines += ['Files: [compare.json](compare.json) (everything, per-plant values included), '
              '[compare.csv](compare.csv) (one row per design).', '']
    return '\n'.join(lines)


def write_outputs(comp: Comparison, out_dir: str | os.PathLike[str], *, plots: bool = True
                  ) -> tuple[dict[str, Path], list[str]]:
    """Write the comparison: PNG plots, ``compare.json``, ``compare.csv`` and ``report.md``.

    Parameters
    ----------
    comp
        The comparison.
    out_dir
        The output directory (created if missing).
    plots
        Draw the PNG plots (needs matplotlib; without it they are skipped with a warning).

    Returns
    -------
    files : dict
        Name (``json``, ``csv``, ``report`` and the plot names) -> path written.
    warnings : list of str
        Every warning of the comparison, and any about the outputs.

    Raises
    ------
    OSError
        If the directory or a file cannot be written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    warnings = comp.all_warnings()
    png: dict[str, Path] = {}
    if plots:
        try:
            png = plot_comparison(comp, out)
        except ImportError as exc:
            warnings.append(f'no plots: matplotlib is not available ({exc})')
    for key, name in PLOT_NAMES.items():
        if key not in png:
            # A plot of an earlier comparison in the same directory would mislead.
            (out / name).unlink(missing_ok=True)
    doc = comp.to_dict()
    doc['warnings'] = warnings
    doc['files'] = {k: str(p) for k, p in png.items()}
    files: dict[str, Path] = {'json': out / JSON_NAME, 'csv': out / CSV_NAME,
                              'report': out / REPORT_NAME}
    doc['files'].update({k: str(p) for k, p in files.items()})
    _write_text(files['json'], json.dumps(doc, indent=1, allow_nan=False) + '\n')
    _write_text(files['csv'], _csv_text(to_jsonable(csv_rows(comp))))
    _write_text(files['report'], _report_md(comp, png, warnings))
    files.update(png)
    return files, warnings
