"""A progress bar for long sweeps: count, rate and ETA, on a terminal or a log."""

from __future__ import annotations

import math
import sys
import time
from typing import IO

__all__ = ['Progress']


class Progress:
    """A progress bar on a stream: count, rate and ETA.

    On a terminal the bar is redrawn in place (at most ten times a second);
    otherwise a line is printed every ``every_s`` seconds or every 10 %.

    Parameters
    ----------
    total
        Number of steps.
    stream
        Where to write (default ``sys.stderr``); None disables output.
    label
        Text before the bar.
    every_s
        Seconds between lines when the stream is not a terminal.
    """

    def __init__(self, total: int, stream: IO[str] | None = sys.stderr, label: str = 'solves',
                 every_s: float = 5.0):
        self.total = int(total)
        self.count = 0
        self.stream = stream
        self.label = label
        self.every_s = every_s
        self.tty = bool(stream is not None and getattr(stream, 'isatty', lambda: False)())
        self.t0 = time.perf_counter()
        self._last = -math.inf
        self._last_decile = 0
        self._shown = 0  # count at the last output
        self._width = 0  # length of the last redrawn line
        self._closed = False

    def line(self) -> str:
        """Return the current progress text."""
        el = time.perf_counter() - self.t0
        rate = self.count / el if el > 0 else 0.0
        left = (self.total - self.count) / rate if rate > 0 else math.nan
        frac = self.count / self.total if self.total else 1.0
        bar = '#' * int(round(24 * frac))
        return (f'{self.label} [{bar:<24}] {self.count}/{self.total} {100 * frac:5.1f}% '
                f'{rate:6.1f}/s elapsed {_hms(el)} ETA {_hms(left)}')

    def update(self, n: int = 1) -> None:
        """Advance by ``n`` steps and redraw when due."""
        self.count += n
        if self.stream is None:
            return
        now = time.perf_counter()
        decile = int(10 * self.count / self.total) if self.total else 10
        if self.tty:
            if now - self._last >= 0.1 or self.count >= self.total:
                self._redraw()
                self._last = now
        elif now - self._last >= self.every_s or decile > self._last_decile:
            self.stream.write(self.line() + '\n')
            self.stream.flush()
            self._last, self._last_decile, self._shown = now, decile, self.count

    def _redraw(self) -> None:
        assert self.stream is not None
        text = self.line()
        self.stream.write('\r' + text.ljust(self._width))  # blank what a longer line left
        self.stream.flush()
        self._width, self._shown = len(text), self.count

    def close(self) -> None:
        """Finish the bar with the final count (idempotent)."""
        if self._closed or self.stream is None:
            return
        self._closed = True
        if self.tty:
            self._redraw()
            self.stream.write('\n')
        elif self.count != self._shown:
            self.stream.write(self.line() + '\n')
        self.stream.flush()


def _hms(s: float) -> str:
    if not math.isfinite(s):
        return '--:--'
    s = int(round(s))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f'{h}:{m:02d}:{sec:02d}' if h else f'{m:02d}:{sec:02d}'
