"""The sample-time breakdown: a continuous gain sampled, against discrete designs.

The continuous gain runs as a sampled controller; the discrete one is designed at
each period.

For each sample time T, the largest spectral radius over the support of the held
closed loop ``A_d(Δ) + B_d(Δ) K`` (zero-order hold, 2001-point grid for one
parameter), for the continuous PC gain and for the discrete PC gain designed at T.
Above 1 every such plant diverges. ``python -m pc_robust_ros.report.sample_time OUT``
draws the figure of the README.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from pc_robust_ros.core import UncertainModel, pc_dlqr, pc_lqr
from pc_robust_ros.core.verify import stability_measure, verification_points

__all__ = ['Breakdown', 'breakdown', 'plot_breakdown', 'PERIODS']

FloatArray = NDArray[np.float64]

#: The sample times of the README figure, in seconds.
PERIODS = tuple(np.round(np.arange(0.05, 0.651, 0.05), 2))


@dataclass(frozen=True)
class Breakdown:
    """Max spectral radius against sample time for a continuous and a discrete gain.

    Attributes
    ----------
    periods
        Sample times T (s).
    continuous
        max |eig(A_d + B_d K_c)| over the grid, K_c the continuous PC gain.
    discrete
        The same for the discrete PC gain designed at each T (NaN where no design).
    order
        The PC order of both designs.
    """

    periods: FloatArray
    continuous: FloatArray
    discrete: FloatArray
    order: int

    def breaks_between(self) -> tuple[float, float] | None:
        """Return the two periods between which the continuous gain's radius passes 1."""
        above = np.flatnonzero(self.continuous >= 1.0)
        if above.size == 0 or above[0] == 0:
            return None
        return float(self.periods[above[0] - 1]), float(self.periods[above[0]])


def breakdown(model: UncertainModel, periods: Sequence[float] = PERIODS, order: int = 5
              ) -> Breakdown:
    """Compute the breakdown of a continuous model's PC gain under sampling."""
    Kc = pc_lqr(model, order=order, worst_case_reference=False, verify=False).K
    points, _ = verification_points(model)
    cont, disc = [], []
    for T in periods:
        held = model.held(float(T))
        cont.append(float(stability_measure(held.closed_loop(Kc, points), True).max()))
        r = pc_dlqr(model, float(T), order=order, worst_case_reference=False, verify=False)
        disc.append(float(stability_measure(held.closed_loop(r.K, points), True).max())
                    if r.ok else float('nan'))
    return Breakdown(np.asarray(periods, dtype=float), np.array(cont), np.array(disc), order)


def plot_breakdown(b: Breakdown, path: Path, title: str = '') -> Path:
    """Draw the breakdown figure to ``path`` (PNG) and return the path."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    ax.plot(b.periods, b.continuous, 'o-', color='tab:red',
            label=f'continuous PC gain (order {b.order}), sampled')
    ax.plot(b.periods, b.discrete, 's-', color='tab:blue',
            label=f'discrete PC gain (order {b.order}) designed at T')
    ax.axhline(1.0, color='k', lw=0.8, ls='--')
    ax.set_xlabel('sample time T (s), zero-order hold')
    ax.set_ylabel(r'max$_\Delta$ spectral radius of $A_d + B_d K$')
    ax.set_ylim(0.8, min(2.0, max(1.2, float(np.nanmax(b.continuous)) * 1.05)))
    ax.grid(True, alpha=0.3)
    ax.legend(loc='upper left')
    if title:
        ax.set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Draw the README figure for the embedded F-16: ``python -m ... OUT.png``."""
    from pc_robust_ros.params import load_model

    args = sys.argv[1:] if argv is None else argv
    out = Path(args[0] if args else 'docs/sample_time.png')
    b = breakdown(load_model())
    plot_breakdown(b, out, 'F-16: a continuous gain under sampling')
    for T, c, d in zip(b.periods, b.continuous, b.discrete, strict=True):
        print(f'T = {T:.2f} s: continuous {c:.4f}, discrete {d:.4f}')
    print(f'the continuous gain breaks between T = {b.breaks_between()} s; figure {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
