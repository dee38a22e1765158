"""CDR encoding and decoding of the message types a run log holds.

Plain CDR, little endian (encapsulation 0x00 0x01, options 0x00 0x00), as
rmw_fastrtps writes it. The float arrays go straight through numpy's buffers,
which keeps logging and reading fast (see ``bench/bench_runs.py``).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import MessageError
from .schema import FLOAT64, FLOAT64_MULTIARRAY, GAIN_LABELS, STRING

__all__ = ['MultiArray', 'encode_float64_multiarray', 'encode_matrix', 'encode_float64',
           'encode_string', 'decode_float64_multiarray', 'decode_float64', 'decode_string',
           'DECODERS', 'layout']

FloatArray = NDArray[np.float64]

# Alignment counts from the end of the 4-byte encapsulation header.

_CDR_LE = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_F64 = struct.Struct('<d')
_MAX_U32 = 2 ** 32 - 1


def _pad(out: bytearray, n: int) -> None:
    r = (len(out) - 4) % n
    if r:
        out += b'\x00' * (n - r)


def _put_u32(out: bytearray, value: int, name: str) -> None:
    if not 0 <= value <= _MAX_U32:
        raise MessageError(f'{name} must fit in uint32, got {value}')
    _pad(out, 4)
    out += _U32.pack(value)


def _put_string(out: bytearray, text: str, name: str) -> None:
    if not isinstance(text, str):
        raise MessageError(f'{name} must be a str, got {type(text).__name__}')
    raw = text.encode('utf-8')
    if b'\x00' in raw:
        raise MessageError(f'{name} must not contain NUL characters')
    _put_u32(out, len(raw) + 1, name)
    out += raw
    out += b'\x00'


def encode_float64_multiarray(data: Any, dims: Sequence[tuple[str, int, int]],
                              data_offset: int = 0) -> bytes:
    """Return a CDR-serialised ``std_msgs/msg/Float64MultiArray``.

    Parameters
    ----------
    data
        The values, any shape; written flat in C order.
    dims
        ``layout.dim``: ``(label, size, stride)`` per dimension, outermost first.
    data_offset
        ``layout.data_offset``.

    Raises
    ------
    MessageError
        If a label is not a str or a size, stride or offset does not fit in uint32.
    """
    arr = np.ascontiguousarray(data, dtype='<f8')
    out = bytearray(_CDR_LE)
    _put_u32(out, len(dims), 'layout.dim')
    for i, dim in enumerate(dims):
        label, size, stride = dim
        _put_string(out, label, f'layout.dim[{i}].label')
        _put_u32(out, int(size), f'layout.dim[{i}].size')
        _put_u32(out, int(stride), f'layout.dim[{i}].stride')
    _put_u32(out, int(data_offset), 'layout.data_offset')
    _put_u32(out, arr.size, 'data')
    # rmw_fastrtps aligns the first double even when there is none; so does this.
    _pad(out, 8)
    # One copy of the values, straight from numpy's buffer.
    return b''.join((out, memoryview(arr).cast('B')))


def encode_matrix(M: Any, labels: Sequence[str] = GAIN_LABELS) -> bytes:
    """Return a matrix as a CDR ``Float64MultiArray`` in this package's layout.

    ``layout.dim[0] = (labels[0], rows, rows * cols)``,
    ``layout.dim[1] = (labels[1], cols, cols)``, ``data_offset = 0``, row-major data.

    Raises
    ------
    MessageError
        If ``M`` is not 2-d or ``labels`` does not hold two labels.
    """
    arr = np.asarray(M, dtype=float)
    if arr.ndim != 2:
        raise MessageError(f'M must be a 2-d matrix, got shape {arr.shape}')
    if len(labels) != 2:
        raise MessageError(f'labels must be two labels (rows, cols), got {tuple(labels)}')
    rows, cols = arr.shape
    return encode_float64_multiarray(arr, ((labels[0], rows, rows * cols),
                                           (labels[1], cols, cols)))


def encode_float64(value: float) -> bytes:
    """Return a CDR-serialised ``std_msgs/msg/Float64``."""
    return _CDR_LE + _F64.pack(float(value))


def encode_string(text: str) -> bytes:
    """Return a CDR-serialised ``std_msgs/msg/String``.

    Raises
    ------
    MessageError
        If ``text`` is not a str or contains a NUL character.
    """
    out = bytearray(_CDR_LE)
    _put_string(out, text, 'data')
    return bytes(out)


class _CdrIn:
    """A bounds-checked reader of plain little-endian CDR."""

    __slots__ = ('buf', 'pos', 'end')

    def __init__(self, buf: bytes | memoryview) -> None:
        self.buf = buf
        self.end = len(buf)
        if self.end < 4:
            raise MessageError(f'message is {self.end} bytes, shorter than a CDR header')
        head = bytes(buf[:2])
        if head != b'\x00\x01':
            raise MessageError(f'message is not plain little-endian CDR (encapsulation '
                               f'{head.hex()}, expected 0001)')
        self.pos = 4

    def take(self, n: int, align: int, what: str) -> int:
        p = self.pos
        r = (p - 4) % align
        if r:
            p += align - r
        if p + n > self.end:
            raise MessageError(f'message ends inside {what}')
        self.pos = p + n
        return p

    def u8(self, what: str) -> int:
        return self.buf[self.take(1, 1, what)]

    def u32(self, what: str) -> int:
        return _U32.unpack_from(self.buf, self.take(4, 4, what))[0]

    def f64(self, what: str) -> float:
        return _F64.unpack_from(self.buf, self.take(8, 8, what))[0]

    def string(self, what: str) -> str:
        n = self.u32(what)
        if n == 0:
            return ''
        p = self.take(n, 1, what)
        raw = bytes(self.buf[p:p + n])
        if raw[-1] != 0:
            raise MessageError(f'{what} is not NUL-terminated')
        try:
            return raw[:-1].decode('utf-8')
        except UnicodeDecodeError as exc:
            raise MessageError(f'{what} is not UTF-8: {exc}') from None


@dataclass(frozen=True)
class MultiArray:
    """A decoded ``Float64MultiArray``: the labels of its dimensions and the shaped values.

    Attributes
    ----------
    labels
        ``layout.dim[i].label``, outermost first.
    array
        The values, shaped by ``layout.dim[i].size`` (1-d when there are no dims).
    """

    labels: tuple[str, ...]
    array: FloatArray

    def matrix(self, labels: Sequence[str] | None = None) -> FloatArray:
        """Return the array as a matrix, checking it is 2-d (and its labels, when given).

        Raises
        ------
        MessageError
            If the array is not 2-d or its labels differ from ``labels``.
        """
        if self.array.ndim != 2:
            raise MessageError(f'layout must have 2 dimensions, got {self.array.ndim}')
        if labels is not None and tuple(labels) != self.labels:
            raise MessageError(f'layout labels must be {tuple(labels)}, got {self.labels}')
        return self.array


def layout(buf: bytes | memoryview) -> tuple[tuple[str, ...], tuple[int, ...], int, int]:
    """Return a Float64MultiArray's labels, shape, first value's byte offset and count.

    The layout must be the row-major one this package writes (``data_offset`` may be
    > 0), else MessageError names the field that is wrong.
    """
    cdr = _CdrIn(buf)
    ndim = cdr.u32('layout.dim')
    labels, sizes, strides = [], [], []
    for i in range(ndim):
        labels.append(cdr.string(f'layout.dim[{i}].label'))
        sizes.append(cdr.u32(f'layout.dim[{i}].size'))
        strides.append(cdr.u32(f'layout.dim[{i}].stride'))
    offset = cdr.u32('layout.data_offset')
    count = cdr.u32('data')
    start = cdr.take(0, 8, 'data') if count else cdr.pos
    if start + 8 * count > cdr.end:
        raise MessageError(f'message ends inside data ({count} values announced)')
    expected = [math.prod(sizes[i:]) for i in range(ndim)]
    if strides != expected:
        raise MessageError(f'layout strides must be {tuple(expected)} for a row-major '
                           f'{"x".join(map(str, sizes))} array, got {tuple(strides)}')
    if ndim:
        if count != offset + expected[0]:
            raise MessageError(f'data has {count} values, the layout says {offset} + '
                               f'{"x".join(map(str, sizes))}')
    elif offset > count:
        raise MessageError(f'layout.data_offset {offset} is past the {count} values')
    n = expected[0] if ndim else count - offset
    return tuple(labels), tuple(sizes) if ndim else (n,), start + 8 * offset, n


def decode_float64_multiarray(buf: bytes | memoryview) -> MultiArray:
    """Decode a CDR ``Float64MultiArray`` into a :class:`MultiArray`, checking its layout.

    The layout must be row-major and contiguous (``stride[i] = size[i] * stride[i+1]``,
    last stride = last size) with exactly ``data_offset + stride[0]`` values.

    Raises
    ------
    MessageError
        If the bytes are not such a message, naming the field that is wrong.
    """
    labels, shape, start, n = layout(buf)
    values = np.frombuffer(buf, dtype='<f8', count=n, offset=start).astype(float)
    return MultiArray(labels, values.reshape(shape))


def decode_float64(buf: bytes | memoryview) -> float:
    """Decode a CDR ``std_msgs/msg/Float64``."""
    return _CdrIn(buf).f64('data')


def decode_string(buf: bytes | memoryview) -> str:
    """Decode a CDR ``std_msgs/msg/String``."""
    return _CdrIn(buf).string('data')


#: The decoder of each message type, by type name.
DECODERS = {
    FLOAT64_MULTIARRAY: decode_float64_multiarray,
    FLOAT64: decode_float64,
    STRING: decode_string,
}
