"""The resumable CSV log of a sweep: one row per solve, appended and fsync'ed as it completes.

An interrupted sweep leaves a valid file, and a rerun skips every solve already
in it.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import IO, Any

from pc_robust_ros.core.errors import PcRobustError

from .specs import _BOOL, _FLOAT, _INT, CSV_COLUMNS, SolveSpec, normalise, row_key

__all__ = ['SolveLog', 'SolveLogError', 'read_solves', 'CSV_NAME']

#: The file name of the solve log in a sweep's output directory.
CSV_NAME = 'solves.csv'


class SolveLogError(PcRobustError, ValueError):
    """A solve log that is not this sweep's (another version or model, a bad row); names it."""


def _encode(k: str, v: Any) -> str:
    if v is None:
        return ''
    if k in _BOOL:
        return 'true' if v else 'false'
    if k in _FLOAT:
        return repr(float(v))  # shortest repr: reads back to the same float
    return str(v)


def _decode(k: str, s: str) -> Any:
    if s == '':
        return None
    if k in _INT:
        return int(s)
    if k in _FLOAT:
        return float(s)
    if k in _BOOL:
        if s not in ('true', 'false'):
            raise SolveLogError(f'column {k}: expected true or false, got {s!r}')
        return s == 'true'
    return s


def read_solves(path: str | Path) -> list[dict[str, Any]]:
    """Read a solve log; a missing file is an empty log.

    A last line cut short (a run killed while writing) is ignored.

    Parameters
    ----------
    path
        The CSV file.

    Returns
    -------
    list of dict
        One row per solve, typed as :func:`solve_one` returns them.

    Raises
    ------
    SolveLogError
        If the file is not a solve log (other columns, or a malformed row).
    """
    path = Path(path)
    if not path.exists():
        return []
    text = path.read_text(encoding='utf-8')
    if text and not text.endswith('\n'):
        text = text[:text.rfind('\n') + 1]  # a row cut short by a kill
    lines = text.splitlines(keepends=True)
    if not lines:
        return []
    reader = csv.reader(lines)
    header = next(reader)
    if tuple(header) != CSV_COLUMNS:
        raise SolveLogError(f'{path}: not a solve log of this version (columns {header[:4]}...); '
                            'use another --out directory')
    rows = []
    for n, fields in enumerate(reader, start=2):
        if len(fields) != len(CSV_COLUMNS):
            raise SolveLogError(f'{path}:{n}: expected {len(CSV_COLUMNS)} fields, got '
                                f'{len(fields)}')
        try:
            rows.append({k: _decode(k, s) for k, s in zip(CSV_COLUMNS, fields, strict=True)})
        except ValueError as exc:  # int() and float() of a field, or a bool column's
            raise SolveLogError(f'{path}:{n}: {exc}') from None
    return rows


class SolveLog:
    """The CSV log of a sweep: read what is done, append each new solve and flush it.

    Each row is written with a single write and flushed (and fsync'ed), so an
    interrupted sweep leaves a valid log. ``close()`` is idempotent; ``with``
    closes.

    Parameters
    ----------
    path
        The CSV file; created with a header when missing.
    model_hash
        The hash of the model being swept. A log holding another model's
        solves is refused.

    Raises
    ------
    SolveLogError
        If the file is not a solve log, or holds another model's solves.
    """

    def __init__(self, path: str | Path, model_hash: str):
        self.path = Path(path)
        self.rows = read_solves(self.path)
        other = {r['model_hash'] for r in self.rows} - {model_hash}
        if other:
            raise SolveLogError(f'{self.path} holds solves of another model (hash '
                                f'{sorted(other)[0]}, this one is {model_hash}); use another --out')
        self._done = {row_key(r) for r in self.rows}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: IO[str] | None = open(self.path, 'a+', encoding='utf-8', newline='')
        # Drop a row (or header) cut short by a kill, so that rows start on a new line.
        self._fh.seek(0)
        data = self._fh.read()
        keep = len(data[:data.rfind('\n') + 1].encode('utf-8'))
        if keep != len(data.encode('utf-8')):
            self._fh.truncate(keep)
        if keep == 0:
            self._write([list(CSV_COLUMNS)])
        self.appended = 0

    def done(self, spec: SolveSpec) -> bool:
        """Return True when the log already holds this solve."""
        return spec.key in self._done

    def append(self, row: dict[str, Any]) -> None:
        """Append one row and flush it to disk."""
        if self._fh is None:
            raise SolveLogError(f'{self.path}: the log is closed')
        row = normalise(row)
        self._write([[_encode(k, row[k]) for k in CSV_COLUMNS]])
        self.rows.append(row)
        self._done.add(row_key(row))
        self.appended += 1

    def _write(self, records: list[list[str]]) -> None:
        assert self._fh is not None
        buf = _CsvLine()
        csv.writer(buf, lineterminator='\n').writerows(records)
        self._fh.write(buf.text)  # one write per row: a kill cannot interleave rows
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> SolveLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _CsvLine:
    """A tiny text sink for csv.writer."""

    def __init__(self) -> None:
        self.text = ''

    def write(self, s: str) -> int:
        self.text += s
        return len(s)
