"""Run logs: MCAP files of CDR-serialised ROS 2 messages, laid out as rosbag2 bags.

One run is one directory ``<log_dir>/<stamp>_<design>/`` holding
``<stamp>_<design>_0.mcap`` and a rosbag2 ``metadata.yaml`` (format version 9, the
one ROS 2 Jazzy's rosbag2 writes), so that on a ROS 2 install ``ros2 bag info DIR``
and ``ros2 bag play DIR`` accept it, and Foxglove opens the ``.mcap`` directly.
Nothing here imports ROS: the message definitions are embedded, and the CDR
encoding of the few message types a run uses is written out by hand (the
float arrays go through numpy, which keeps logging well above 50 MB/s).

Layout of a matrix ``M`` (``rows x cols``) in a ``std_msgs/msg/Float64MultiArray``:
``layout.dim[0] = (label0, rows, rows * cols)``, ``layout.dim[1] = (label1, cols, cols)``,
``data_offset = 0``, data row-major. States use the labels ``('samples', 'states')``,
inputs ``('samples', 'inputs')`` and gains ``('rows', 'cols')``. Readers check the
layout and reject one that does not match.

Crash safety: :meth:`RunWriter.flush` (called by the writer's timer thread every
``flush_period_s`` seconds while there is unflushed data, or by the caller) closes the
current chunk, writes it and fsyncs the file, so a crash loses at most what was
written since.
:class:`RunReader` reads a file cut off by a crash up to its last complete chunk,
and says so in :attr:`RunReader.warnings`.

Examples
--------
>>> with RunWriter('runs', 'pc') as w:
...     w.add_topic('/sim/gain', FLOAT64_MULTIARRAY, qos='latched', labels=GAIN_LABELS)
...     w.add_topic('/sim/states', FLOAT64_MULTIARRAY, labels=STATE_LABELS)
...     w.write_matrix('/sim/gain', K, log_time_ns=t0)
...     for k in range(steps):
...         w.write_matrix('/sim/states', X[k], log_time_ns=t0 + k * dt_ns)
>>> run = load_run(w.path)
>>> run.topics['/sim/states'].values.shape   # (steps, samples, n)
"""

from __future__ import annotations

import errno
import importlib.util
import json
import math
import os
import re
import struct
import threading
import time
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml
from numpy.typing import NDArray

if TYPE_CHECKING:
    from .model import UncertainModel

__all__ = [
    'DIAGNOSTIC_ARRAY',
    'FLOAT64',
    'FLOAT64_MULTIARRAY',
    'GAIN_LABELS',
    'INPUT_LABELS',
    'MESSAGE_TYPES',
    'METADATA_FILE',
    'QOS_PRESETS',
    'ROSBAG2_METADATA_VERSION',
    'STATE_LABELS',
    'STRING',
    'DiagnosticArray',
    'DiagnosticStatus',
    'MessageType',
    'MultiArray',
    'QosProfile',
    'Run',
    'RunLogError',
    'RunMessage',
    'RunReader',
    'RunWriter',
    'TopicInfo',
    'TopicSeries',
    'decode_diagnostic_array',
    'decode_float64',
    'decode_float64_multiarray',
    'decode_string',
    'encode_diagnostic_array',
    'encode_float64',
    'encode_float64_multiarray',
    'encode_matrix',
    'encode_string',
    'load_run',
    'model_metadata',
    'versions_metadata',
]

FloatArray = NDArray[np.float64]

FLOAT64_MULTIARRAY = 'std_msgs/msg/Float64MultiArray'
FLOAT64 = 'std_msgs/msg/Float64'
STRING = 'std_msgs/msg/String'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'

#: Float64MultiArray labels of the sample plants' states, inputs, and of a gain.
STATE_LABELS = ('samples', 'states')
INPUT_LABELS = ('samples', 'inputs')
GAIN_LABELS = ('rows', 'cols')

#: The rosbag2 metadata format of ROS 2 Jazzy (rosbag2 0.26): QoS profiles as YAML
#: lists with policy names, not numbers.
ROSBAG2_METADATA_VERSION = 9
METADATA_FILE = 'metadata.yaml'
_ROS_DISTRO = 'jazzy'


class RunLogError(RuntimeError):
    """An input/output failure or a corrupt file, with the path it concerns.

    Attributes
    ----------
    path
        The file or directory.
    reason
        What went wrong (for an OSError, its text).
    """

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f'{self.path}: {reason}')


# -- message definitions ------------------------------------------------------------
# The .msg texts of the installed interfaces (ros-jazzy-std-msgs, -diagnostic-msgs,
# -builtin-interfaces 5.3.6 / 2.0.3), so that core needs no ROS install.

_FLOAT64_MULTIARRAY_MSG = '''\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# Please look at the MultiArrayLayout message definition for
# documentation on all multiarrays.

MultiArrayLayout  layout        # specification of data layout
float64[]         data          # array of data
'''

_MULTIARRAY_LAYOUT_MSG = '''\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# The multiarray declares a generic multi-dimensional array of a
# particular data type.  Dimensions are ordered from outer most
# to inner most.
#
# Accessors should ALWAYS be written in terms of dimension stride
# and specified outer-most dimension first.
#
# multiarray(i,j,k) = data[data_offset + dim_stride[1]*i + dim_stride[2]*j + k]
#
# A standard, 3-channel 640x480 image with interleaved color channels
# would be specified as:
#
# dim[0].label  = "height"
# dim[0].size   = 480
# dim[0].stride = 3*640*480 = 921600  (note dim[0] stride is just size of image)
# dim[1].label  = "width"
# dim[1].size   = 640
# dim[1].stride = 3*640 = 1920
# dim[2].label  = "channel"
# dim[2].size   = 3
# dim[2].stride = 3
#
# multiarray(i,j,k) refers to the ith row, jth column, and kth channel.

MultiArrayDimension[] dim # Array of dimension properties
uint32 data_offset        # padding bytes at front of data
'''

_MULTIARRAY_DIMENSION_MSG = '''\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string label   # label of given dimension
uint32 size    # size of given dimension (in type units)
uint32 stride  # stride of given dimension
'''

_FLOAT64_MSG = '''\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

float64 data
'''

_STRING_MSG = '''\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string data
'''

_DIAGNOSTIC_ARRAY_MSG = '''\
# This message is used to send diagnostic information about the state of the robot.
std_msgs/Header header # for timestamp
DiagnosticStatus[] status # an array of components being reported on
'''

_DIAGNOSTIC_STATUS_MSG = '''\
# This message holds the status of an individual component of the robot.

# Possible levels of operations.
byte OK=0
byte WARN=1
byte ERROR=2
byte STALE=3

# Level of operation enumerated above.
byte level
# A description of the test/component reporting.
string name
# A description of the status.
string message
# A hardware unique string.
string hardware_id
# An array of values associated with the status.
KeyValue[] values

'''

_KEY_VALUE_MSG = '''\
# What to label this value when viewing.
string key
# A value to track over time.
string value
'''

_HEADER_MSG = '''\
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
'''

_TIME_MSG = '''\
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.
# e.g.
# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
'''

_SEPARATOR = '=' * 80


def _concatenate(root: str, deps: Sequence[tuple[str, str]]) -> str:
    # The concatenated form rosbag2 and mcap_ros2 use: each dependency after a line of
    # 80 '=' and a 'MSG: pkg/Type' line.
    parts = [root]
    for name, text in deps:
        parts.append(f'\n{_SEPARATOR}\nMSG: {name}\n{text}')
    return ''.join(parts)


@dataclass(frozen=True)
class MessageType:
    """A ROS 2 message type a run log can hold.

    Attributes
    ----------
    name
        The full type name, e.g. ``std_msgs/msg/Float64MultiArray``.
    definition
        The concatenated ``ros2msg`` definition (the MCAP schema data).
    type_hash
        The RIHS01 type description hash of ROS 2 Jazzy's interface.
    """

    name: str
    definition: str
    type_hash: str


#: The message types a :class:`RunWriter` can register, by full name.
MESSAGE_TYPES: dict[str, MessageType] = {
    t.name: t for t in (
        MessageType(FLOAT64_MULTIARRAY, _concatenate(_FLOAT64_MULTIARRAY_MSG, [
            ('std_msgs/MultiArrayLayout', _MULTIARRAY_LAYOUT_MSG),
            ('std_msgs/MultiArrayDimension', _MULTIARRAY_DIMENSION_MSG)]),
            'RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f'),
        MessageType(FLOAT64, _FLOAT64_MSG,
                    'RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a'),
        MessageType(STRING, _STRING_MSG,
                    'RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18'),
        MessageType(DIAGNOSTIC_ARRAY, _concatenate(_DIAGNOSTIC_ARRAY_MSG, [
            ('std_msgs/Header', _HEADER_MSG),
            ('builtin_interfaces/Time', _TIME_MSG),
            ('diagnostic_msgs/DiagnosticStatus', _DIAGNOSTIC_STATUS_MSG),
            ('diagnostic_msgs/KeyValue', _KEY_VALUE_MSG)]),
            'RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e'),
    )
}


# -- CDR ------------------------------------------------------------------------------
# Plain CDR, little endian (encapsulation 0x00 0x01, options 0x00 0x00), as rmw_fastrtps
# writes it. Alignment counts from the end of the 4-byte encapsulation header.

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
        raise ValueError(f'{name} must fit in uint32, got {value}')
    _pad(out, 4)
    out += _U32.pack(value)


def _put_string(out: bytearray, text: str, name: str) -> None:
    if not isinstance(text, str):
        raise ValueError(f'{name} must be a str, got {type(text).__name__}')
    raw = text.encode('utf-8')
    if b'\x00' in raw:
        raise ValueError(f'{name} must not contain NUL characters')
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
    ValueError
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
    ValueError
        If ``M`` is not 2-d or ``labels`` does not hold two labels.
    """
    arr = np.asarray(M, dtype=float)
    if arr.ndim != 2:
        raise ValueError(f'M must be a 2-d matrix, got shape {arr.shape}')
    if len(labels) != 2:
        raise ValueError(f'labels must be two labels (rows, cols), got {tuple(labels)}')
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
    ValueError
        If ``text`` is not a str or contains a NUL character.
    """
    out = bytearray(_CDR_LE)
    _put_string(out, text, 'data')
    return bytes(out)


@dataclass(frozen=True)
class DiagnosticStatus:
    """One ``diagnostic_msgs/msg/DiagnosticStatus``: level 0 OK, 1 WARN, 2 ERROR, 3 STALE."""

    level: int
    name: str
    message: str = ''
    hardware_id: str = ''
    values: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class DiagnosticArray:
    """A ``diagnostic_msgs/msg/DiagnosticArray``, its header stamp in nanoseconds."""

    stamp_ns: int
    frame_id: str
    status: tuple[DiagnosticStatus, ...]


def encode_diagnostic_array(status: Iterable[DiagnosticStatus], stamp_ns: int,
                            frame_id: str = '') -> bytes:
    """Return a CDR-serialised ``diagnostic_msgs/msg/DiagnosticArray``.

    Raises
    ------
    ValueError
        If a level is not in 0..255 or a text field is not a str, naming the field.
    """
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    if not -2 ** 31 <= sec < 2 ** 31:
        raise ValueError(f'stamp_ns is out of the int32 seconds range: {stamp_ns}')
    out = bytearray(_CDR_LE)
    out += struct.pack('<iI', sec, nsec)
    _put_string(out, frame_id, 'header.frame_id')
    items = list(status)
    _put_u32(out, len(items), 'status')
    for i, st in enumerate(items):
        if not 0 <= int(st.level) <= 255:
            raise ValueError(f'status[{i}].level must be in 0..255, got {st.level}')
        out.append(int(st.level))
        _put_string(out, st.name, f'status[{i}].name')
        _put_string(out, st.message, f'status[{i}].message')
        _put_string(out, st.hardware_id, f'status[{i}].hardware_id')
        _put_u32(out, len(st.values), f'status[{i}].values')
        for j, (key, value) in enumerate(st.values):
            _put_string(out, key, f'status[{i}].values[{j}].key')
            _put_string(out, value, f'status[{i}].values[{j}].value')
    return bytes(out)


class _CdrIn:
    """A bounds-checked reader of plain little-endian CDR."""

    __slots__ = ('buf', 'pos', 'end')

    def __init__(self, buf: bytes | memoryview) -> None:
        self.buf = buf
        self.end = len(buf)
        if self.end < 4:
            raise ValueError(f'message is {self.end} bytes, shorter than a CDR header')
        head = bytes(buf[:2])
        if head != b'\x00\x01':
            raise ValueError(f'message is not plain little-endian CDR (encapsulation '
                             f'{head.hex()}, expected 0001)')
        self.pos = 4

    def take(self, n: int, align: int, what: str) -> int:
        p = self.pos
        r = (p - 4) % align
        if r:
            p += align - r
        if p + n > self.end:
            raise ValueError(f'message ends inside {what}')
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
            raise ValueError(f'{what} is not NUL-terminated')
        try:
            return raw[:-1].decode('utf-8')
        except UnicodeDecodeError as exc:
            raise ValueError(f'{what} is not UTF-8: {exc}') from None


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
        ValueError
            If the array is not 2-d or its labels differ from ``labels``.
        """
        if self.array.ndim != 2:
            raise ValueError(f'layout must have 2 dimensions, got {self.array.ndim}')
        if labels is not None and tuple(labels) != self.labels:
            raise ValueError(f'layout labels must be {tuple(labels)}, got {self.labels}')
        return self.array


def _layout(buf: bytes | memoryview) -> tuple[tuple[str, ...], tuple[int, ...], int, int]:
    # Returns labels, shape, and where and how many values to read, after checking the
    # layout is the row-major one this package writes (data_offset may be > 0).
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
        raise ValueError(f'message ends inside data ({count} values announced)')
    expected = [math.prod(sizes[i:]) for i in range(ndim)]
    if strides != expected:
        raise ValueError(f'layout strides must be {tuple(expected)} for a row-major '
                         f'{"x".join(map(str, sizes))} array, got {tuple(strides)}')
    if ndim:
        if count != offset + expected[0]:
            raise ValueError(f'data has {count} values, the layout says {offset} + '
                             f'{"x".join(map(str, sizes))}')
    elif offset > count:
        raise ValueError(f'layout.data_offset {offset} is past the {count} values')
    n = expected[0] if ndim else count - offset
    return tuple(labels), tuple(sizes) if ndim else (n,), start + 8 * offset, n


def decode_float64_multiarray(buf: bytes | memoryview) -> MultiArray:
    """Decode a CDR ``Float64MultiArray`` into a :class:`MultiArray`, checking its layout.

    The layout must be row-major and contiguous (``stride[i] = size[i] * stride[i+1]``,
    last stride = last size) with exactly ``data_offset + stride[0]`` values.

    Raises
    ------
    ValueError
        If the bytes are not such a message, naming the field that is wrong.
    """
    labels, shape, start, n = _layout(buf)
    values = np.frombuffer(buf, dtype='<f8', count=n, offset=start).astype(float)
    return MultiArray(labels, values.reshape(shape))


def decode_float64(buf: bytes | memoryview) -> float:
    """Decode a CDR ``std_msgs/msg/Float64``."""
    return _CdrIn(buf).f64('data')


def decode_string(buf: bytes | memoryview) -> str:
    """Decode a CDR ``std_msgs/msg/String``."""
    return _CdrIn(buf).string('data')


def decode_diagnostic_array(buf: bytes | memoryview) -> DiagnosticArray:
    """Decode a CDR ``diagnostic_msgs/msg/DiagnosticArray``."""
    cdr = _CdrIn(buf)
    sec = struct.unpack_from('<i', cdr.buf, cdr.take(4, 4, 'header.stamp.sec'))[0]
    nsec = cdr.u32('header.stamp.nanosec')
    frame_id = cdr.string('header.frame_id')
    status = []
    for i in range(cdr.u32('status')):
        level = cdr.u8(f'status[{i}].level')
        name = cdr.string(f'status[{i}].name')
        message = cdr.string(f'status[{i}].message')
        hardware_id = cdr.string(f'status[{i}].hardware_id')
        values = tuple((cdr.string(f'status[{i}].values[{j}].key'),
                        cdr.string(f'status[{i}].values[{j}].value'))
                       for j in range(cdr.u32(f'status[{i}].values')))
        status.append(DiagnosticStatus(level, name, message, hardware_id, values))
    return DiagnosticArray(sec * 1_000_000_000 + nsec, frame_id, tuple(status))


_DECODERS = {
    FLOAT64_MULTIARRAY: decode_float64_multiarray,
    FLOAT64: decode_float64,
    STRING: decode_string,
    DIAGNOSTIC_ARRAY: decode_diagnostic_array,
}


# -- QoS ------------------------------------------------------------------------------

# RMW_DURATION_INFINITE, as rosbag2 records a publisher's unset deadline and lifespan.
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}


@dataclass(frozen=True)
class QosProfile:
    """The QoS a topic was offered with, as rosbag2 stores it for replay.

    ``ros2 bag play`` re-offers the recorded reliability and durability, so a
    ``transient_local`` topic (a latched gain) reaches late subscribers on replay too.

    Attributes
    ----------
    reliability
        ``'reliable'`` or ``'best_effort'``.
    durability
        ``'volatile'`` or ``'transient_local'``.
    depth
        The history depth (keep-last), >= 1.
    """

    reliability: str = 'reliable'
    durability: str = 'volatile'
    depth: int = 10

    def __post_init__(self) -> None:
        if self.reliability not in ('reliable', 'best_effort'):
            raise ValueError(f"qos reliability must be 'reliable' or 'best_effort', "
                             f'got {self.reliability!r}')
        if self.durability not in ('volatile', 'transient_local'):
            raise ValueError(f"qos durability must be 'volatile' or 'transient_local', "
                             f'got {self.durability!r}')
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 1:
            raise ValueError(f'qos depth must be an integer >= 1, got {self.depth!r}')

    def to_rosbag2(self) -> dict[str, Any]:
        """Return the profile as one entry of rosbag2's ``offered_qos_profiles`` (v9)."""
        return {
            'history': 'keep_last',
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': dict(_INFINITE),
            'lifespan': dict(_INFINITE),
            'liveliness': 'automatic',
            'liveliness_lease_duration': dict(_INFINITE),
            'avoid_ros_namespace_conventions': False,
        }


#: Named profiles: ``latched`` (reliable, transient_local, depth 1) for gains and
#: reports, ``reliable`` (volatile, depth 10) and ``sensor_data`` (best effort, depth 5)
#: for high-rate streams.
QOS_PRESETS: dict[str, QosProfile] = {
    'latched': QosProfile('reliable', 'transient_local', 1),
    'reliable': QosProfile('reliable', 'volatile', 10),
    'sensor_data': QosProfile('best_effort', 'volatile', 5),
}


def _qos_yaml(profile: QosProfile) -> str:
    # The MCAP channel's offered_qos_profiles: the same list, as a YAML string.
    return yaml.safe_dump([profile.to_rosbag2()], sort_keys=False, default_flow_style=False)


# -- metadata helpers ---------------------------------------------------------------

def _as_str(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str)


def model_metadata(model: UncertainModel) -> dict[str, str]:
    """Return a model as an MCAP metadata record: its hash, sizes and flat parameters.

    Values that are not strings are JSON (``model.A`` is a JSON list of entries).
    """
    out = {'hash': model.hash, 'n': str(model.n), 'm': str(model.m), 'd': str(model.d)}
    out.update({k: _as_str(v) for k, v in model.to_parameters().items()})
    return out


def versions_metadata() -> dict[str, str]:
    """Return the versions of Python and of the packages a run depends on."""
    import platform
    from importlib import metadata as md

    out = {'python': platform.python_version()}
    for dist in ('pc_robust_ros', 'numpy', 'scipy', 'mcap', 'mcap-ros2-support'):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = 'not installed'
    return out


def _check_metadata(name: Any, data: Any) -> dict[str, str]:
    if not isinstance(name, str) or not name:
        raise ValueError(f'metadata name must be a non-empty str, got {name!r}')
    if not isinstance(data, Mapping):
        raise ValueError(f'metadata[{name!r}] must be a mapping of str to str, '
                         f'got {type(data).__name__}')
    out = {}
    for k, v in data.items():
        if not isinstance(k, str):
            raise ValueError(f'metadata[{name!r}] keys must be str, got {k!r}')
        out[k] = _as_str(v)
    return out


# -- writer ---------------------------------------------------------------------------

_TOPIC_RE = re.compile(r'^(/[A-Za-z_][A-Za-z0-9_]*)+$')
_NAME_RE = re.compile(r'^[A-Za-z0-9][A-Za-z0-9_.-]*$')
_MAX_U64 = 2 ** 64 - 1
_MAX_SUFFIX = 10_000


def _write_all(fd: int, data: bytes | bytearray | memoryview) -> None:
    """Write all of ``data`` to ``fd``; a short write is retried, an error raised."""
    view = memoryview(data).cast('B')
    while view.nbytes:
        n = os.write(fd, view)
        view = view[n:]


class _Sink:
    """The output stream handed to mcap's Writer: straight to the file descriptor.

    No user-space buffer: mcap already hands over whole records and chunks, an error
    (disk full) surfaces at the write that caused it, and a flush has nothing to lose.
    """

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        n = len(data)
        if n:
            _write_all(self.fd, data)
            self.pos += n
        return n

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass


@dataclass
class _Topic:
    name: str
    type: MessageType
    qos: QosProfile
    channel_id: int
    labels: tuple[str, str] | None
    count: int = 0


class RunWriter:
    """Write one run as a rosbag2-style directory holding one MCAP file.

    Parameters
    ----------
    log_dir
        The directory that holds the runs (created if missing).
    design
        The design's name (letters, digits, ``_ . -``): part of the run's name.
    stamp
        The run's time stamp in its name; default the local time as
        ``YYYY_MM_DD-HH_MM_SS``. The run directory is ``<stamp>_<design>``, with a
        suffix ``_1``, ``_2``, ... when that exists: an existing run is never touched.
    metadata
        MCAP metadata records to write first: name -> {key: value}; values that are not
        strings are written as JSON (e.g. ``{'model': model_metadata(model),
        'versions': versions_metadata(), 'seed': {'seed': '7'}}``).
    chunk_size
        Bytes of messages per MCAP chunk (a chunk is also closed by every flush).
    compression
        Chunk compression: ``'none'`` (default), ``'lz4'`` or ``'zstd'`` (needs the
        zstandard module).
    flush_period_s
        A timer thread flushes unflushed data this many seconds after the last flush;
        None disables it (call :meth:`flush`). A failure of a timed flush is raised by
        the next call.
    custom_data
        Extra ``custom_data`` of ``metadata.yaml`` (str -> str).

    Attributes
    ----------
    path : pathlib.Path
        The run directory.
    mcap_path : pathlib.Path
        The MCAP file in it.

    Raises
    ------
    RunLogError
        If the directory or file cannot be created or written (the path and the
        operating system's reason are in the message). Every later call raises it too.
    ValueError
        If an argument is malformed, naming it.

    Notes
    -----
    The methods are thread-safe. ``close()`` is idempotent; ``with RunWriter(...) as w``
    closes the run on leaving the block, also on an exception.
    """

    def __init__(self, log_dir: str | os.PathLike[str], design: str, *, stamp: str | None = None,
                 metadata: Mapping[str, Mapping[str, Any]] | None = None,
                 chunk_size: int = 4 * 1024 * 1024, compression: str = 'none',
                 flush_period_s: float | None = 1.0,
                 custom_data: Mapping[str, str] | None = None) -> None:
        from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

        if not isinstance(design, str) or not _NAME_RE.match(design):
            raise ValueError(f'design must be a name of letters, digits and _ . - '
                             f'(starting with a letter or digit), got {design!r}')
        if stamp is None:
            stamp = time.strftime('%Y_%m_%d-%H_%M_%S')
        if not isinstance(stamp, str) or not _NAME_RE.match(stamp):
            raise ValueError(f'stamp must be letters, digits and _ . -, got {stamp!r}')
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise ValueError(f'chunk_size must be an integer >= 1 (bytes), got {chunk_size!r}')
        kinds = {'none': CompressionType.NONE, 'lz4': CompressionType.LZ4,
                 'zstd': CompressionType.ZSTD}
        if compression not in kinds:
            raise ValueError(f"compression must be 'none', 'lz4' or 'zstd', got {compression!r}")
        module = {'lz4': 'lz4', 'zstd': 'zstandard'}.get(compression)
        if module is not None and importlib.util.find_spec(module) is None:
            raise ValueError(f'compression {compression!r} needs the {module} package, '
                             f'which is not installed')
        if flush_period_s is not None:
            try:
                period = float(flush_period_s)
            except (TypeError, ValueError):
                raise ValueError(f'flush_period_s must be a number of seconds or None, '
                                 f'got {flush_period_s!r}') from None
            if not (math.isfinite(period) and period > 0):
                raise ValueError(f'flush_period_s must be > 0 or None, got {flush_period_s!r}')
            flush_period_s = period
        records = {n: _check_metadata(n, d) for n, d in (metadata or {}).items()}
        self._custom = {'design': design, **_check_metadata('custom_data', custom_data or {})}

        self.design = design
        self._lock = threading.RLock()
        self._failure: RunLogError | None = None
        self._closed = False
        self._fd = -1
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._count = 0
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._flush_period = flush_period_s
        self._dirty = False
        self._stop = threading.Event()
        self._flusher: threading.Thread | None = None
        self.path = self._create_directory(Path(log_dir), f'{stamp}_{design}')
        self.mcap_path = self.path / f'{self.path.name}_0.mcap'
        try:
            self._fd = os.open(self.mcap_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL
                               | getattr(os, 'O_CLOEXEC', 0), 0o644)
        except OSError as exc:
            raise self._fail(exc, 'cannot create the run file', self.mcap_path) from None
        self._mcap = Writer(_Sink(self._fd), chunk_size=chunk_size,
                            compression=kinds[compression])
        try:
            self._io('writing the header', self._mcap.start, 'ros2',
                     f'pc_robust_ros; {LIBRARY_IDENTIFIER}')
            for name, data in records.items():
                self._io('writing metadata', self._mcap.add_metadata, name, data)
            self._io('syncing the new run', self._sync, True)
        except RunLogError:
            self.close()
            raise
        self._last_flush = time.monotonic()
        if flush_period_s is not None:
            self._flusher = threading.Thread(target=self._flush_periodically, daemon=True,
                                             name=f'runlog-flush-{self.path.name}')
            self._flusher.start()

    # -- creation and failure ---------------------------------------------------------
    def _create_directory(self, log_dir: Path, base: str) -> Path:
        try:
            log_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise self._fail(exc, 'cannot create the log directory', log_dir) from None
        for i in range(_MAX_SUFFIX):
            path = log_dir / (base if i == 0 else f'{base}_{i}')
            try:
                # mkdir is the exclusive claim: it fails if another run took the name.
                path.mkdir()
                return path
            except FileExistsError:
                continue
            except OSError as exc:
                raise self._fail(exc, 'cannot create the run directory', path) from None
        raise self._fail(None, f'no free run name after {_MAX_SUFFIX} tries', log_dir / base)

    def _fail(self, exc: OSError | None, what: str, path: Path | None = None) -> RunLogError:
        reason = what if exc is None else f'{what}: {exc.strerror or exc}'
        if exc is not None and exc.errno == errno.ENOSPC:
            reason += ' (the disk is full)'
        err = RunLogError(path if path is not None else getattr(self, 'mcap_path', ''),
                          reason)
        self._failure = err
        return err

    def _io(self, what: str, fn: Any, *args: Any) -> Any:
        if self._failure is not None:
            raise RunLogError(self._failure.path,
                              f'the run log failed earlier ({self._failure.reason}); '
                              f'nothing more is written')
        if self._closed:
            raise RunLogError(self.mcap_path, 'the run log is closed')
        try:
            return fn(*args)
        except OSError as exc:
            raise self._fail(exc, f'error {what}') from None

    def _sync(self, directory: bool = False) -> None:
        os.fsync(self._fd)
        if directory:
            # The new file's directory entry must reach the disk too.
            dfd = os.open(self.path, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)

    # -- topics and messages ------------------------------------------------------------
    @property
    def topics(self) -> dict[str, tuple[str, QosProfile, int]]:
        """Return the registered topics: name -> (type, QoS, messages written)."""
        with self._lock:
            return {n: (t.type.name, t.qos, t.count) for n, t in self._topics.items()}

    @property
    def message_count(self) -> int:
        """Return the number of messages written so far."""
        return self._count

    @property
    def closed(self) -> bool:
        """Return True once :meth:`close` has run."""
        return self._closed

    def add_topic(self, name: str, type: str, *, qos: str | QosProfile = 'reliable',
                  labels: Sequence[str] | None = None) -> str:
        """Register a topic, its message type and the QoS it is offered with.

        Parameters
        ----------
        name
            A global ROS topic name, e.g. ``/sim/states``.
        type
            One of :data:`MESSAGE_TYPES`, e.g. :data:`FLOAT64_MULTIARRAY`.
        qos
            A :data:`QOS_PRESETS` name (``'latched'``, ``'reliable'``, ``'sensor_data'``)
            or a :class:`QosProfile`.
        labels
            For a ``Float64MultiArray`` topic, the two labels :meth:`write_matrix` uses
            (default ``('rows', 'cols')``).

        Returns
        -------
        str
            The topic name.

        Raises
        ------
        ValueError
            If the name, type, QoS or labels are malformed, or the topic exists with a
            different type or QoS.
        RunLogError
            If writing fails.
        """
        if not isinstance(name, str) or not _TOPIC_RE.match(name):
            raise ValueError(f'topic name must be a global ROS name like /sim/states, '
                             f'got {name!r}')
        if type not in MESSAGE_TYPES:
            raise ValueError(f'topic {name}: type must be one of {sorted(MESSAGE_TYPES)}, '
                             f'got {type!r}')
        if isinstance(qos, str):
            if qos not in QOS_PRESETS:
                raise ValueError(f'topic {name}: qos must be one of {sorted(QOS_PRESETS)} '
                                 f'or a QosProfile, got {qos!r}')
            qos = QOS_PRESETS[qos]
        elif not isinstance(qos, QosProfile):
            raise ValueError(f'topic {name}: qos must be a preset name or a QosProfile, '
                             f'got {qos!r}')
        lab: tuple[str, str] | None = None
        if type == FLOAT64_MULTIARRAY:
            lab = tuple(labels) if labels is not None else GAIN_LABELS  # type: ignore[assignment]
            if len(lab) != 2 or not all(isinstance(s, str) and s for s in lab):
                raise ValueError(f'topic {name}: labels must be two non-empty str, got {labels!r}')
        elif labels is not None:
            raise ValueError(f'topic {name}: labels apply to {FLOAT64_MULTIARRAY} only')
        with self._lock:
            old = self._topics.get(name)
            if old is not None:
                if (old.type.name, old.qos, old.labels) != (type, qos, lab):
                    raise ValueError(f'topic {name} is already registered as {old.type.name} '
                                     f'with {old.qos}')
                return name
            mtype = MESSAGE_TYPES[type]
            schema_id = self._schemas.get(type)
            if schema_id is None:
                schema_id = self._io('writing a schema', self._mcap.register_schema, type,
                                     'ros2msg', mtype.definition.encode())
                self._schemas[type] = schema_id
            channel_id = self._io('writing a channel', self._mcap.register_channel, name,
                                  'cdr', schema_id, {'offered_qos_profiles': _qos_yaml(qos),
                                                     'topic_type_hash': mtype.type_hash})
            self._topics[name] = _Topic(name, mtype, qos, channel_id, lab)
        return name

    def write(self, topic: str, data: bytes | bytearray | memoryview, *,
              log_time_ns: int | None = None, publish_time_ns: int | None = None) -> None:
        """Write one serialised message.

        Parameters
        ----------
        topic
            A registered topic.
        data
            The CDR bytes (see the ``encode_*`` functions).
        log_time_ns
            When it was logged, in ns since the epoch; default now. Readers order
            messages by this time.
        publish_time_ns
            When it was published; default ``log_time_ns``.

        Raises
        ------
        ValueError
            If the topic is unknown or a time is not a uint64.
        RunLogError
            If writing fails, or failed before.
        """
        with self._lock:
            t = self._topics.get(topic)
            if t is None:
                raise ValueError(f'topic {topic!r} is not registered (add_topic first)')
            log_ns = time.time_ns() if log_time_ns is None else _check_time(log_time_ns,
                                                                            'log_time_ns')
            pub_ns = log_ns if publish_time_ns is None else _check_time(publish_time_ns,
                                                                       'publish_time_ns')
            self._io('writing a message', self._mcap.add_message, t.channel_id, log_ns,
                     data, pub_ns, t.count & 0xFFFFFFFF)
            t.count += 1
            self._count += 1
            if self._start_ns is None or log_ns < self._start_ns:
                self._start_ns = log_ns
            if self._end_ns is None or log_ns > self._end_ns:
                self._end_ns = log_ns
            self._dirty = True

    def _typed(self, topic: str, type: str) -> _Topic:
        t = self._topics.get(topic)
        if t is None:
            raise ValueError(f'topic {topic!r} is not registered (add_topic first)')
        if t.type.name != type:
            raise ValueError(f'topic {topic} carries {t.type.name}, not {type}')
        return t

    def write_matrix(self, topic: str, M: Any, **times: int | None) -> None:
        """Write a matrix on a ``Float64MultiArray`` topic, with the topic's labels.

        ``times`` are ``log_time_ns`` and ``publish_time_ns``, as for :meth:`write`.
        """
        t = self._typed(topic, FLOAT64_MULTIARRAY)
        self.write(topic, encode_matrix(M, t.labels or GAIN_LABELS), **times)

    def write_float64(self, topic: str, value: float, **times: int | None) -> None:
        """Write a ``std_msgs/msg/Float64`` (``times`` as for :meth:`write`)."""
        self._typed(topic, FLOAT64)
        self.write(topic, encode_float64(value), **times)

    def write_string(self, topic: str, text: str, **times: int | None) -> None:
        """Write a ``std_msgs/msg/String`` (``times`` as for :meth:`write`)."""
        self._typed(topic, STRING)
        self.write(topic, encode_string(text), **times)

    def write_json(self, topic: str, obj: Any, **times: int | None) -> None:
        """Write ``obj`` as JSON in a ``std_msgs/msg/String`` (non-finite floats are null)."""
        from .result import to_jsonable

        self.write_string(topic, json.dumps(to_jsonable(obj), allow_nan=False,
                                            sort_keys=True), **times)

    def write_diagnostics(self, topic: str, status: Iterable[DiagnosticStatus],
                          stamp_ns: int | None = None, frame_id: str = '',
                          **times: int | None) -> None:
        """Write a ``diagnostic_msgs/msg/DiagnosticArray`` (stamp default: the log time)."""
        self._typed(topic, DIAGNOSTIC_ARRAY)
        log_ns = times.get('log_time_ns')
        if log_ns is None:
            log_ns = times['log_time_ns'] = time.time_ns()
        stamp = log_ns if stamp_ns is None else stamp_ns
        self.write(topic, encode_diagnostic_array(status, stamp, frame_id), **times)

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Write an MCAP metadata record ``name`` -> {key: value} (values as for ``metadata``).

        Raises
        ------
        ValueError
            If the name or a key is not a str.
        RunLogError
            If writing fails.
        """
        record = _check_metadata(name, data)
        with self._lock:
            self._io('writing metadata', self._mcap.add_metadata, name, record)
            self._dirty = True

    # -- flushing and closing -------------------------------------------------------------
    def flush(self) -> None:
        """Close the current chunk, write it and fsync the file.

        After it returns, a crash loses nothing written before the call.

        Raises
        ------
        RunLogError
            If writing or syncing fails.
        """
        with self._lock:
            self._io('flushing', self._mcap.flush)
            self._io('syncing', self._sync)
            self._last_flush = time.monotonic()
            self._dirty = False

    def _flush_periodically(self) -> None:
        assert self._flush_period is not None
        wait = self._flush_period
        while not self._stop.wait(wait):
            with self._lock:
                if self._closed or self._failure is not None:
                    return
                wait = self._flush_period
                if not self._dirty:
                    continue
                due = self._last_flush + self._flush_period - time.monotonic()
                if due > 0:
                    wait = due
                    continue
                try:
                    self.flush()
                except RunLogError:
                    return  # kept in self._failure: the next call raises it

    def close(self) -> None:
        """Finish the run: summary and footer, fsync, and ``metadata.yaml``. Idempotent.

        After a failure, closing only releases the file: what was flushed stays as it
        is, readable by :class:`RunReader` as a cut-off run.

        Raises
        ------
        RunLogError
            If writing the end of the file or ``metadata.yaml`` fails.
        """
        self._stop.set()
        if self._flusher is not None and self._flusher is not threading.current_thread():
            self._flusher.join()
        with self._lock:
            if self._closed:
                return
            try:
                if self._failure is None:
                    info = self.bag_metadata()
                    self._io('writing the rosbag2 record', self._mcap.add_metadata, 'rosbag2',
                             {'serialized_metadata': yaml.safe_dump(
                                 info, sort_keys=False, default_flow_style=False)})
                    self._io('finishing the file', self._mcap.finish)
                    self._io('syncing', self._sync)
                    self._write_metadata_yaml(info)
            finally:
                self._closed = True
                if self._fd >= 0:
                    try:
                        os.close(self._fd)
                    except OSError:
                        pass
                    self._fd = -1

    finish = close

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- rosbag2 metadata ---------------------------------------------------------------
    def bag_metadata(self) -> dict[str, Any]:
        """Return the run's rosbag2 ``BagMetadata`` (version 9) as written at close."""
        start = self._start_ns or 0
        duration = (self._end_ns - start) if self._end_ns is not None else 0
        name = self.mcap_path.name
        return {
            'version': ROSBAG2_METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._count,
            'topics_with_message_count': [{
                'topic_metadata': {
                    'name': t.name,
                    'type': t.type.name,
                    'serialization_format': 'cdr',
                    'offered_qos_profiles': [t.qos.to_rosbag2()],
                    'type_description_hash': t.type.type_hash,
                },
                'message_count': t.count,
            } for t in self._topics.values()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [name],
            'files': [{
                'path': name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': self._count,
            }],
            'custom_data': dict(self._custom),
            'ros_distro': _ROS_DISTRO,
        }

    def _write_metadata_yaml(self, info: dict[str, Any]) -> None:
        text = yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=False,
                              default_flow_style=False)
        final = self.path / METADATA_FILE
        tmp = self.path / f'.{METADATA_FILE}.tmp'
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            try:
                _write_all(fd, text.encode())
                os.fsync(fd)
            finally:
                os.close(fd)
            # Atomic: a reader sees no metadata.yaml or the whole one.
            os.replace(tmp, final)
            dfd = os.open(self.path, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
        except OSError as exc:
            raise self._fail(exc, 'error writing metadata.yaml', final) from None


def _check_time(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f'{name} must be an integer number of nanoseconds, got {value!r}')
    v = int(value)
    if not 0 <= v <= _MAX_U64:
        raise ValueError(f'{name} must be in [0, 2**64), got {v}')
    return v


# -- reader ---------------------------------------------------------------------------

_MAGIC = b'\x89MCAP0\r\n'
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_METADATA, _OP_DATA_END, _OP_STATISTICS = 0x0C, 0x0F, 0x0B
_MSG_HEAD = struct.Struct('<HIQQ')
_CHUNK_HEAD = struct.Struct('<QQQI')
_U16 = struct.Struct('<H')
_U64 = struct.Struct('<Q')


class _CorruptError(Exception):
    """Malformed content (not a cut-off): becomes a RunLogError naming the file."""


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a run log.

    Attributes
    ----------
    name, type
        Topic name and full message type name.
    count
        Messages read from the file.
    qos
        The offered QoS profiles recorded with it (rosbag2 entries), possibly empty.
    channel_metadata
        The MCAP channel's metadata.
    """

    name: str
    type: str
    count: int
    qos: tuple[dict[str, Any], ...]
    channel_metadata: dict[str, str]


@dataclass(frozen=True)
class RunMessage:
    """One message of a run log: topic, times in ns, and the payload.

    The payload is decoded by type: a :class:`MultiArray`, a float, a str, a
    :class:`DiagnosticArray`; raw CDR bytes for other types (or ``decode=False``).
    """

    topic: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    type: str
    payload: Any


@dataclass(frozen=True)
class TopicSeries:
    """All the messages of one topic, stacked.

    Attributes
    ----------
    name, type
        Topic name and message type.
    log_time_ns, publish_time_ns
        Times of the messages, int64 arrays ``(N,)``, in log-time order.
    values
        ``Float64MultiArray``: an array ``(N, *shape)``; ``Float64``: ``(N,)``;
        ``String``: a list of str; other types: a list of payloads.
    labels
        The ``Float64MultiArray`` labels (the same for every message), else None.
    """

    name: str
    type: str
    log_time_ns: NDArray[np.int64]
    publish_time_ns: NDArray[np.int64]
    values: Any
    labels: tuple[str, ...] | None = None


@dataclass(frozen=True)
class Run:
    """A whole run loaded into memory (see :func:`load_run`).

    Attributes
    ----------
    path
        The MCAP file read.
    topics
        Per topic, its :class:`TopicSeries`.
    metadata
        The MCAP metadata records, name -> {key: value}.
    truncated
        Whether the file was cut off (then it holds its complete chunks only).
    warnings
        What the reader noticed: a cut-off, disagreements with ``metadata.yaml``.
    """

    path: Path
    topics: dict[str, TopicSeries]
    metadata: dict[str, dict[str, str]]
    truncated: bool
    warnings: list[str] = field(default_factory=list)


def _str_at(buf: Any, p: int, end: int, what: str) -> tuple[str, int]:
    if p + 4 > end:
        raise _CorruptError(f'{what} is cut inside its record')
    n = _U32.unpack_from(buf, p)[0]
    q = p + 4 + n
    if q > end:
        raise _CorruptError(f'{what} runs past the end of its record')
    try:
        return bytes(buf[p + 4:q]).decode('utf-8'), q
    except UnicodeDecodeError:
        raise _CorruptError(f'{what} is not UTF-8') from None


def _map_at(buf: Any, p: int, end: int, what: str) -> tuple[dict[str, str], int]:
    if p + 4 > end:
        raise _CorruptError(f'{what} is cut inside its record')
    q = p + 4 + _U32.unpack_from(buf, p)[0]
    if q > end:
        raise _CorruptError(f'{what} runs past the end of its record')
    p += 4
    out = {}
    while p < q:
        k, p = _str_at(buf, p, q, what)
        v, p = _str_at(buf, p, q, what)
        out[k] = v
    return out, q


class RunReader:
    """Read a run log: a run directory or its ``.mcap`` file.

    The file is read at once. One written by :class:`RunWriter` and closed reads
    completely; one cut off by a crash (no summary or footer, perhaps a partial last
    record) reads up to its last complete chunk, with ``truncated`` set and a warning.

    Parameters
    ----------
    path
        A run directory (its ``metadata.yaml`` names the file; else its one ``.mcap``)
        or an ``.mcap`` file.

    Attributes
    ----------
    path : pathlib.Path
        The MCAP file read.
    directory : pathlib.Path or None
        The run directory, when one was given.
    header : tuple of str
        The MCAP header's profile and library.
    truncated : bool
        Whether the file was cut off.
    warnings : list of str
        What the reader noticed.
    topics : dict
        Per topic name, its :class:`TopicInfo`.
    metadata : dict
        The MCAP metadata records, name -> {key: value}.
    bag_metadata : dict or None
        The ``rosbag2_bagfile_information`` of ``metadata.yaml``, when there is one.
    chunks : list of tuple
        The complete chunks read: (file offset, record length, message count).
    message_count, start_ns, end_ns
        Messages read, and their first and last log times (0 when none).

    Raises
    ------
    RunLogError
        If the path does not hold a readable run, or the file is corrupt (not a cut-off:
        a bad magic, a chunk whose CRC fails, a malformed record).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        p = Path(path)
        self.warnings: list[str] = []
        self.bag_metadata: dict[str, Any] | None = None
        self.directory = p if p.is_dir() else None
        self.path = self._locate(p)
        try:
            with open(self.path, 'rb') as f:
                self._buf = f.read()
        except OSError as exc:
            raise RunLogError(self.path, f'cannot read the run file: {exc.strerror or exc}'
                              ) from None
        self._buffers: list[bytes] = [self._buf]
        self._schemas: dict[int, tuple[str, str]] = {}
        self._channels: dict[int, tuple[str, str, int, dict[str, str]]] = {}
        self._index: list[tuple[int, int, int, int, int, int, int]] = []
        self.metadata: dict[str, dict[str, str]] = {}
        self.chunks: list[tuple[int, int, int]] = []
        self.truncated = False
        self.header: tuple[str, str] | None = None
        self._statistics_count: int | None = None
        try:
            self._scan()
        except RunLogError:
            raise
        except _CorruptError as exc:
            raise RunLogError(self.path, f'corrupt MCAP file: {exc}') from None
        except (struct.error, ValueError, IndexError, RuntimeError) as exc:
            raise RunLogError(self.path, f'corrupt MCAP file: {exc}') from None
        self._index.sort()
        self._finish()

    # -- locating ---------------------------------------------------------------------
    def _locate(self, p: Path) -> Path:
        if p.is_file():
            return p
        if not p.is_dir():
            raise RunLogError(p, 'no such run directory or MCAP file')
        meta = p / METADATA_FILE
        if meta.is_file():
            try:
                doc = yaml.safe_load(meta.read_text())
                info = doc['rosbag2_bagfile_information']
                files = [str(f) for f in info['relative_file_paths']]
                self.bag_metadata = info
            except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
                self.warnings.append(f'{METADATA_FILE} is unreadable ({exc}); using the .mcap '
                                     f'file of the directory')
            else:
                if len(files) != 1:
                    raise RunLogError(meta, f'expected one file in relative_file_paths, '
                                            f'got {files}')
                return p / files[0]
        found = sorted(p.glob('*.mcap'))
        if len(found) != 1:
            raise RunLogError(p, f'expected one .mcap file in the run directory, found '
                                 f'{len(found)}')
        return found[0]

    # -- scanning ---------------------------------------------------------------------
    def _scan(self) -> None:
        buf = self._buf
        size = len(buf)
        name = self.path.name
        if size < 8 or buf[:8] != _MAGIC:
            if _MAGIC.startswith(buf[:8]) and size < 8:
                self._cut(f'{name} is cut off before its first record')
                return
            raise _CorruptError('not an MCAP file (bad magic)')
        pos = 8
        in_summary = False
        while True:
            if pos == size:
                what = 'in its summary' if in_summary else 'with no summary'
                self._cut(f'{name} is cut off {what}: recovered {self._n()} messages from '
                          f'{len(self.chunks)} complete chunks')
                return
            if size - pos < 9 or pos + 9 + _U64.unpack_from(buf, pos + 1)[0] > size:
                if buf.count(0, pos) == size - pos:
                    tail = f'; the last {size - pos} bytes are zeros'
                else:
                    tail = f'; the last {size - pos} bytes are an incomplete record'
                self._cut(f'{name} is cut off: recovered {self._n()} messages from '
                          f'{len(self.chunks)} complete chunks{tail}')
                return
            op = buf[pos]
            body = pos + 9
            end = body + _U64.unpack_from(buf, pos + 1)[0]
            if op == 0:
                if buf.count(0, pos) == size - pos:
                    self._cut(f'{name} is cut off: recovered {self._n()} messages from '
                              f'{len(self.chunks)} complete chunks; the last {size - pos} '
                              f'bytes are zeros')
                    return
                raise _CorruptError(f'invalid record (opcode 0x00) at byte {pos}')
            try:
                self._record(op, body, end)
            except _CorruptError as exc:
                raise _CorruptError(f'{exc} (record at byte {pos})') from None
            pos = end
            if op == _OP_DATA_END:
                in_summary = True
            elif op == _OP_FOOTER:
                break
        rest = buf[pos:]
        if rest != _MAGIC:
            if _MAGIC.startswith(rest):
                self._cut(f'{name} is cut off in its closing magic; all '
                          f'{self._n()} messages are there')
            else:
                self.warnings.append(f'{name} has {len(rest)} unexpected bytes after its '
                                     f'footer')

    def _n(self) -> int:
        return len(self._index)

    def _cut(self, warning: str) -> None:
        self.truncated = True
        self.warnings.append(warning)

    def _record(self, op: int, p: int, end: int) -> None:
        buf = self._buf
        if op == _OP_CHUNK:
            self._chunk(p, end)
        elif op == _OP_MESSAGE:
            self._message(buf, 0, p, end)
        elif op == _OP_SCHEMA:
            self._schema(buf, p, end)
        elif op == _OP_CHANNEL:
            self._channel(buf, p, end)
        elif op == _OP_METADATA:
            name, q = _str_at(buf, p, end, 'metadata name')
            self.metadata[name], _ = _map_at(buf, q, end, f'metadata {name!r}')
        elif op == _OP_HEADER:
            profile, q = _str_at(buf, p, end, 'header profile')
            library, _ = _str_at(buf, q, end, 'header library')
            self.header = (profile, library)
        elif op == _OP_STATISTICS:
            if end - p < 8:
                raise _CorruptError('statistics record is too short')
            self._statistics_count = _U64.unpack_from(buf, p)[0]
        # Indexes, attachments, summary offsets: not needed to read the messages.

    def _chunk(self, p: int, end: int) -> None:
        buf = self._buf
        if end - p < _CHUNK_HEAD.size + 4:
            raise _CorruptError('chunk record is too short')
        _, _, usize, crc = _CHUNK_HEAD.unpack_from(buf, p)
        compression, q = _str_at(buf, p + _CHUNK_HEAD.size, end, 'chunk compression')
        if q + 8 > end:
            raise _CorruptError('chunk record is too short')
        n = _U64.unpack_from(buf, q)[0]
        start, stop = q + 8, q + 8 + n
        if stop > end:
            raise _CorruptError('chunk records run past the end of the chunk')
        if compression == '':
            data: Any = memoryview(buf)[start:stop]
            index, base = 0, start
        else:
            data = self._decompress(compression, memoryview(buf)[start:stop], usize)
            self._buffers.append(data)
            index, base = len(self._buffers) - 1, 0
        if len(data) != usize:
            raise _CorruptError(f'chunk holds {len(data)} bytes, its header says {usize}')
        if crc and zlib.crc32(data) != crc:
            raise _CorruptError('chunk CRC does not match its data')
        before = len(self._index)
        source = self._buffers[index]
        i, limit = base, base + usize
        while i < limit:
            if limit - i < 9:
                raise _CorruptError('chunk ends inside a record header')
            op = source[i]
            body = i + 9
            stop_ = body + _U64.unpack_from(source, i + 1)[0]
            if stop_ > limit:
                raise _CorruptError('a record runs past the end of its chunk')
            if op == _OP_MESSAGE:
                self._message(source, index, body, stop_)
            elif op == _OP_CHANNEL:
                self._channel(source, body, stop_)
            elif op == _OP_SCHEMA:
                self._schema(source, body, stop_)
            i = stop_
        self.chunks.append((p - 9, end - p + 9, len(self._index) - before))

    def _decompress(self, compression: str, data: memoryview, usize: int) -> bytes:
        if compression == 'lz4':
            import lz4.frame

            return lz4.frame.decompress(data)
        if compression == 'zstd':
            try:
                import zstandard
            except ImportError:
                raise RunLogError(self.path, 'the file has zstd chunks; install the '
                                             'zstandard package to read it') from None
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        raise _CorruptError(f'unknown chunk compression {compression!r}')

    def _message(self, source: Any, index: int, p: int, end: int) -> None:
        if end - p < _MSG_HEAD.size:
            raise _CorruptError('message record is too short')
        channel, seq, log_ns, pub_ns = _MSG_HEAD.unpack_from(source, p)
        if channel not in self._channels:
            raise _CorruptError(f'message on unknown channel {channel}')
        self._index.append((log_ns, len(self._index), channel, pub_ns, seq, index,
                            p + _MSG_HEAD.size, end))

    def _schema(self, buf: Any, p: int, end: int) -> None:
        if end - p < 2:
            raise _CorruptError('schema record is too short')
        sid = _U16.unpack_from(buf, p)[0]
        name, q = _str_at(buf, p + 2, end, 'schema name')
        encoding, _ = _str_at(buf, q, end, 'schema encoding')
        self._schemas[sid] = (name, encoding)

    def _channel(self, buf: Any, p: int, end: int) -> None:
        if end - p < 4:
            raise _CorruptError('channel record is too short')
        cid, sid = struct.unpack_from('<HH', buf, p)
        topic, q = _str_at(buf, p + 4, end, 'channel topic')
        encoding, q = _str_at(buf, q, end, 'channel message encoding')
        meta, _ = _map_at(buf, q, end, 'channel metadata')
        if sid and sid not in self._schemas:
            raise _CorruptError(f'channel {topic} refers to unknown schema {sid}')
        self._channels[cid] = (topic, encoding, sid, meta)

    # -- summary ------------------------------------------------------------------------
    def _finish(self) -> None:
        counts: dict[int, int] = {}
        for entry in self._index:
            counts[entry[2]] = counts.get(entry[2], 0) + 1
        self.topics: dict[str, TopicInfo] = {}
        self._types: dict[int, str] = {}
        for cid, (topic, _enc, sid, meta) in self._channels.items():
            type_name = self._schemas[sid][0] if sid else ''
            self._types[cid] = type_name
            qos: tuple[dict[str, Any], ...] = ()
            text = meta.get('offered_qos_profiles', '')
            if text:
                try:
                    loaded = yaml.safe_load(text)
                    qos = tuple(loaded) if isinstance(loaded, list) else ()
                except yaml.YAMLError:
                    self.warnings.append(f'topic {topic}: offered_qos_profiles is not YAML')
            old = self.topics.get(topic)
            count = counts.get(cid, 0) + (old.count if old else 0)
            if old is not None and old.type != type_name:
                raise RunLogError(self.path, f'topic {topic} has two types: {old.type} and '
                                             f'{type_name}')
            self.topics[topic] = TopicInfo(topic, type_name, count, qos, meta)
        self.message_count = len(self._index)
        self.start_ns = self._index[0][0] if self._index else 0
        self.end_ns = max((e[0] for e in self._index), default=0)
        if (not self.truncated and self._statistics_count is not None
                and self._statistics_count != self.message_count):
            self.warnings.append(f'{self.path.name}: its statistics count '
                                 f'{self._statistics_count} messages, the file holds '
                                 f'{self.message_count}')
        if self.bag_metadata is not None:
            self._compare_bag_metadata(self.bag_metadata)

    def _compare_bag_metadata(self, info: Mapping[str, Any]) -> None:
        try:
            listed = {t['topic_metadata']['name']: (t['topic_metadata']['type'],
                                                    int(t['message_count']))
                      for t in info.get('topics_with_message_count') or []}
        except (KeyError, TypeError, ValueError) as exc:
            self.warnings.append(f'{METADATA_FILE}: malformed topics_with_message_count ({exc})')
            return
        found = {t.name: (t.type, t.count) for t in self.topics.values()}
        if listed != found:
            self.warnings.append(f'{METADATA_FILE} lists {listed}, the file holds {found}')

    # -- reading messages -------------------------------------------------------------
    def _payload(self, entry: tuple[int, ...]) -> memoryview:
        return memoryview(self._buffers[entry[5]])[entry[6]:entry[7]]

    def _selected(self, topics: Iterable[str] | None) -> list[tuple[int, ...]]:
        if topics is None:
            return self._index
        if isinstance(topics, str):
            topics = [topics]
        wanted = set(topics)
        unknown = wanted - set(self.topics)
        if unknown:
            raise ValueError(f'no such topics in {self.path.name}: {sorted(unknown)} '
                             f'(it has {sorted(self.topics)})')
        ids = {cid for cid, ch in self._channels.items() if ch[0] in wanted}
        return [e for e in self._index if e[2] in ids]

    def messages(self, topics: Iterable[str] | str | None = None, *,
                 decode: bool = True) -> Iterator[RunMessage]:
        """Yield the messages in log-time order (ties in file order).

        Parameters
        ----------
        topics
            A topic name or names to read; default all.
        decode
            Decode the payloads by type (see :class:`RunMessage`); else raw CDR bytes.

        Raises
        ------
        ValueError
            If a topic is not in the run.
        RunLogError
            If a payload does not decode (naming the topic and log time).
        """
        for entry in self._selected(topics):
            topic, type_name = self._channels[entry[2]][0], self._types[entry[2]]
            raw = self._payload(entry)
            decoder = _DECODERS.get(type_name) if decode else None
            if decoder is None:
                payload: Any = bytes(raw)
            else:
                try:
                    payload = decoder(raw)
                except ValueError as exc:
                    raise RunLogError(self.path, f'topic {topic} at log time {entry[0]} ns: '
                                                 f'{exc}') from None
            yield RunMessage(topic, entry[0], entry[3], entry[4], type_name, payload)

    def series(self, topic: str, labels: Sequence[str] | None = None) -> TopicSeries:
        """Return all the messages of one topic, stacked (the fast path for arrays).

        A ``Float64MultiArray`` topic is decoded straight into one array
        ``(N, *shape)``; every message must have the same labels and shape.

        Parameters
        ----------
        topic
            The topic.
        labels
            For a ``Float64MultiArray`` topic, the labels every message must have.

        Raises
        ------
        ValueError
            If the topic is not in the run.
        RunLogError
            If a message does not decode, or its layout differs from the first one's
            (or from ``labels``).
        """
        entries = self._selected([topic])
        type_name = self.topics[topic].type
        log_t = np.fromiter((e[0] for e in entries), dtype=np.int64, count=len(entries))
        pub_t = np.fromiter((e[3] for e in entries), dtype=np.int64, count=len(entries))
        if type_name == FLOAT64_MULTIARRAY:
            values, lab = self._stack(topic, entries, labels)
            return TopicSeries(topic, type_name, log_t, pub_t, values, lab)
        if labels is not None:
            raise ValueError(f'labels apply to {FLOAT64_MULTIARRAY} topics; {topic} is '
                             f'{type_name}')
        items = [m.payload for m in self.messages([topic])]
        if type_name == FLOAT64:
            return TopicSeries(topic, type_name, log_t, pub_t, np.array(items, dtype=float))
        return TopicSeries(topic, type_name, log_t, pub_t, items)

    def _stack(self, topic: str, entries: list[tuple[int, ...]],
               labels: Sequence[str] | None) -> tuple[FloatArray, tuple[str, ...] | None]:
        want = tuple(labels) if labels is not None else None
        first: tuple[tuple[str, ...], tuple[int, ...]] | None = None
        out: FloatArray | None = None
        for i, e in enumerate(entries):
            raw = self._payload(e)
            try:
                lab, shape, start, n = _layout(raw)
            except ValueError as exc:
                raise RunLogError(self.path, f'topic {topic} at log time {e[0]} ns: {exc}'
                                  ) from None
            if first is None:
                first = (lab, shape)
                if want is not None and lab != want:
                    raise RunLogError(self.path, f'topic {topic}: layout labels must be '
                                                 f'{want}, got {lab}')
                out = np.empty((len(entries), *shape))
            elif (lab, shape) != first:
                raise RunLogError(self.path, f'topic {topic} at log time {e[0]} ns: layout '
                                             f'{lab} {shape} differs from the first '
                                             f'message\'s {first[0]} {first[1]}')
            assert out is not None
            out[i] = np.frombuffer(raw, dtype='<f8', count=n, offset=start).reshape(shape)
        if first is None:
            return np.empty((0,)), want
        assert out is not None
        return out, first[0]

    def load(self) -> Run:
        """Return the whole run in memory: every topic as a :class:`TopicSeries`."""
        return Run(self.path, {t: self.series(t) for t in self.topics}, dict(self.metadata),
                   self.truncated, list(self.warnings))

    def close(self) -> None:
        """Release the file's bytes (the reader is unusable afterwards)."""
        self._buf = b''
        self._buffers = []
        self._index = []

    def __enter__(self) -> RunReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def load_run(path: str | os.PathLike[str]) -> Run:
    """Read a run directory or ``.mcap`` file whole: per topic, times and stacked values.

    Raises
    ------
    RunLogError
        As :class:`RunReader`.
    """
    with RunReader(path) as reader:
        return reader.load()
