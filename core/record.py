"""A JSON object with typed fields: the form in which results travel.

A :class:`Record` is a frozen dataclass whose fields are the keys that readers use,
each declared with :func:`key` and a reader that checks and types its value. It reads
a JSON object with :meth:`Record.from_dict`:

- a key it names is checked and typed (a bad value raises
  :class:`~pc_robust_ros.core.errors.ResultError` naming the key, e.g.
  ``verification.expected_cost must be a number or null, got 'abc'``);
- a key it does not name is kept as it is, in :attr:`Record.extra`;
- the keys the object held, in their order, are kept in :attr:`Record.json_keys`;
- a key the object lacks reads as the field's missing value (None, or an empty
  record for the parts every result has).

So ``from_dict(d).to_dict() == d`` for every object ``to_dict`` wrote, key order
included, and a result logged by an older version, or published by another tool,
reads and writes back unchanged. A record made in code (``json_keys`` None) writes
every field it declares, in order (:meth:`Record.layout`), then its ``extra``; its
scalars are trusted (validated where they were computed), the dicts and lists it is
given are read as JSON is.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from enum import Enum
from functools import cache
from typing import Any, ClassVar, TypeVar

import numpy as np

from .errors import ResultError

__all__ = ['Record', 'Reader', 'key', 'to_jsonable', 'number', 'integer', 'boolean', 'text',
           'json_value', 'sequence', 'mapping', 'choice_of', 'record_of', 'records_of',
           'array', 'matrix']

#: A reader: (JSON value, the key's dotted name) -> the typed value; raises ResultError.
Reader = Callable[[Any, str], Any]

_R = TypeVar('_R', bound='Record')


def to_jsonable(obj: Any) -> Any:
    """Return ``obj`` with numpy values turned into plain JSON values (non-finite -> None).

    A :class:`Record` becomes its :meth:`~Record.to_dict`; an enumeration member its value.
    """
    if isinstance(obj, Record):
        return obj.to_dict()
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, str):
        return str(obj)  # an enumeration member becomes its value
    return obj


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + '...'


def _fail(where: str, what: str, value: Any) -> ResultError:
    return ResultError(f'{where} must be {what}, got {_show(value)}')


def key(read: Reader, *, default: Any = None, empty: Callable[[], Any] | None = None,
        required: bool = False) -> Any:
    """Declare a field of a :class:`Record`: the reader of its key, and its missing value.

    The value of a key the object lacks is None, or ``empty()`` when given (e.g. an
    empty record). A record made in code gets ``default`` (or ``empty()``) when it
    does not give the field, unless it is ``required``.
    """
    meta = {'read': read, 'empty': empty}
    if required:
        return field(metadata=meta)
    if empty is not None:
        return field(default_factory=empty, metadata=meta)
    return field(default=default, metadata=meta)


def number(value: Any, where: str) -> Any:
    """Read a number (int or float, numpy's included) or null."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)):
        raise _fail(where, 'a number or null', value)
    return value


def integer(value: Any, where: str) -> Any:
    """Read an integer or null."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise _fail(where, 'an integer or null', value)
    return value


def boolean(value: Any, where: str) -> Any:
    """Read true, false or null."""
    if value is None or isinstance(value, (bool, np.bool_)):
        return value
    raise _fail(where, 'true, false or null', value)


def text(value: Any, where: str) -> str | None:
    """Read a string or null."""
    if value is None or isinstance(value, str):
        return value
    raise _fail(where, 'a string or null', value)


def json_value(value: Any, where: str) -> Any:
    """Read any JSON value, unchecked (a value no reader depends on)."""
    return value


def sequence(item: Reader, what: str = 'a list') -> Reader:
    """Return a reader of a list (as a tuple) whose entries ``item`` reads."""
    def read(value: Any, where: str) -> tuple[Any, ...] | None:
        if value is None:
            return None
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if not isinstance(value, (list, tuple)):
            raise _fail(where, f'{what} or null', value)
        return tuple(item(v, f'{where}[{i}]') for i, v in enumerate(value))
    return read


def mapping(item: Reader) -> Reader:
    """Return a reader of an object of string keys whose values ``item`` reads."""
    def read(value: Any, where: str) -> dict[str, Any] | None:
        if value is None:
            return None
        if not isinstance(value, Mapping):
            raise _fail(where, 'an object or null', value)
        return {str(k): item(v, f'{where}.{k}') for k, v in value.items()}
    return read


def choice_of(kind: type[Enum]) -> Reader:
    """Return a reader of one of the values of the string enumeration ``kind``, or null."""
    def read(value: Any, where: str) -> Any:
        if value is None or isinstance(value, kind):
            return value
        try:
            return kind(value)
        except ValueError:
            allowed = ', '.join(str(m.value) for m in kind)
            raise _fail(where, f'one of {allowed} or null', value) from None
    return read


def record_of(kind: type[_R], *, nullable: bool = True) -> Reader:
    """Return a reader of a nested object, as a record of type ``kind`` (or null)."""
    what = 'an object or null' if nullable else 'an object'

    def read(value: Any, where: str) -> _R | None:
        if isinstance(value, kind) or (value is None and nullable):
            return value
        if not isinstance(value, Mapping):
            raise _fail(where, what, value)
        return kind.from_dict(value, where)
    return read


def records_of(kind: type[_R]) -> Reader:
    """Return a reader of a list of nested objects, as a tuple of records."""
    return sequence(record_of(kind), 'a list of objects')


def array(value: Any, where: str) -> Any:
    """Read an array of numbers of any shape (null entries become NaN) or null."""
    if value is None:
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise _fail(where, 'an array of numbers or null', value) from None


def matrix(value: Any, where: str) -> Any:
    """Read a matrix (a list of rows of numbers; null entries become NaN) or null."""
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise _fail(where, 'a matrix (a list of rows of numbers) or null', value) from None
    if arr.ndim != 2:
        raise _fail(where, 'a matrix (a list of rows of numbers) or null', value)
    return arr


@dataclass(frozen=True, kw_only=True)
class Record:
    """A JSON object with typed fields (see the module docstring).

    Attributes
    ----------
    json_keys
        The keys of the object read, in order; None for a record made in code.
    extra
        The keys this type does not name, with their values as read.
    """

    #: Keys computed from the fields (properties): written by ``to_dict``, not read back.
    derived: ClassVar[tuple[str, ...]] = ()

    json_keys: tuple[str, ...] | None = field(default=None, repr=False)
    extra: Mapping[str, Any] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        # Made in code, scalars and arrays are trusted (the code that computed them owns
        # them); a part given as a plain dict or list is read as from_dict reads it, so
        # that it becomes its record (or tuple) whichever way the result was made.
        for name, read in self.readers().items():
            value = getattr(self, name)
            if isinstance(value, (Mapping, list)):
                object.__setattr__(self, name, read(value, name))

    @classmethod
    @cache
    def readers(cls) -> dict[str, Reader]:
        """Return the reader of each field that is a JSON key, in declaration order."""
        return {f.name: f.metadata['read'] for f in fields(cls) if 'read' in f.metadata}

    @classmethod
    def layout(cls) -> tuple[str, ...]:
        """Return the keys of a record made in code, in order (its fields and derived keys)."""
        return (*cls.readers(), *cls.derived)

    @classmethod
    def from_dict(cls: type[_R], d: Mapping[str, Any], where: str = '') -> _R:
        """Return the record of a JSON object (``where``: its dotted name, for errors).

        Raises
        ------
        ResultError
            If ``d`` is not an object, or a key it names has a value of the wrong type.
        """
        if not isinstance(d, Mapping):
            raise _fail(where or cls.__name__, 'an object', d)
        prefix = f'{where}.' if where else ''
        readers = cls.readers()
        values: dict[str, Any] = {}
        extra: dict[str, Any] = {}
        for k, v in d.items():
            if not isinstance(k, str):
                raise _fail(f'{prefix}{k!r}', 'a string key', k)
            if k in readers:
                values[k] = readers[k](v, prefix + k)
            elif k not in cls.derived:
                extra[k] = v
        for f in fields(cls):
            if f.name in readers and f.name not in values:
                empty = f.metadata['empty']
                values[f.name] = empty() if empty is not None else None
        return cls(**values, json_keys=tuple(d), extra=extra)

    @classmethod
    def empty(cls: type[_R]) -> _R:
        """Return the record of the empty object ``{}`` (it writes ``{}``)."""
        return cls.from_dict({})

    def written_keys(self) -> tuple[str, ...]:
        """Return the keys :meth:`to_dict` writes: those read, or :meth:`layout` and ``extra``."""
        return (*self.layout(), *self.extra) if self.json_keys is None else self.json_keys

    def value_of(self, name: str) -> Any:
        """Return the value of the key ``name``: a field, a derived key, or an extra key."""
        if name in self.readers() or name in self.derived:
            return getattr(self, name)
        return self.extra[name]

    def to_dict(self) -> dict[str, Any]:
        """Return the record as plain JSON values, with the keys :meth:`written_keys`."""
        return {k: to_jsonable(self.value_of(k)) for k in self.written_keys()}

    def __bool__(self) -> bool:
        """Return False for an empty object (``{}``), as for a dict."""
        return self.json_keys is None or bool(self.json_keys)
