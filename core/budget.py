"""The time budget of the checks that follow a design.

A design (pose, solve, certificate and certified region: what ``verify=False,
worst_case_reference=False`` returns) scales with the size of its LMI; the checks
after it (the verification grid or sample, the expected cost, the LMI on that set, the
worst-case reference) scale with the number of plants they look at. A call may spend
on those checks as long as it spent on its design (at least ``REST_MIN_S``): so the
whole call takes at most twice its design plus one chunk of work, and a check that
does not fit is stopped, and named with why, instead of making the call slower
(``docs/numerics.md`` §11).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from .errors import PcRobustError

__all__ = ['Budget', 'BudgetError', 'REST_MIN_S']

#: Seconds the checks may always take, however fast the design was: designs that take
#: seconds are checked in full whatever the machine's load (the F-16 at order 20:
#: 20 ms of checks after a 10 ms design; an 8-parameter worst-case reference, 0.7 s).
REST_MIN_S = 5.0


class BudgetError(PcRobustError, RuntimeError):
    """A check that the time budget has no room left for; the message says which and why."""


@dataclass
class Budget:
    """Seconds granted to the checks after a design, counted from the budget's creation.

    Attributes
    ----------
    design_s
        The time the design took.
    limit_s
        The time granted: ``max(design_s, REST_MIN_S)``.
    """

    design_s: float
    limit_s: float = field(init=False)
    start: float = field(default_factory=time.perf_counter)

    def __post_init__(self) -> None:
        self.limit_s = max(self.design_s, REST_MIN_S)

    @classmethod
    def unlimited(cls) -> Budget:
        """Return a budget that never runs out."""
        return cls(float('inf'))

    def left(self) -> float:
        """Return the seconds left."""
        return self.limit_s - (time.perf_counter() - self.start)

    def check(self, part: str, done: int = 0, total: int = 0) -> None:
        """Raise :class:`BudgetError` naming ``part`` when no time is left.

        ``done`` of ``total`` says how far the part had come (plants, nodes).
        """
        if self.left() > 0:
            return
        where = f' after {done} of {total}' if total else ''
        raise BudgetError(
            f'{part} stopped{where}: the checks after a design may take as long as the '
            f'design ({self.design_s:.3g} s, at least {REST_MIN_S:g} s), and '
            f'{self.limit_s:.3g} s were spent')
