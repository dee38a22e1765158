"""Reading a run: a run directory or its MCAP file, a cut-off one included."""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from .cdr import DECODERS, layout
from .errors import RunLogError
from .schema import FLOAT64, FLOAT64_MULTIARRAY, METADATA_FILE

__all__ = ['RunReader', 'TopicInfo', 'RunMessage', 'TopicSeries']

FloatArray = NDArray[np.float64]

_U32 = struct.Struct('<I')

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

    The payload is decoded by type: a :class:`~pc_robust_ros.runs.cdr.MultiArray`, a
    float, a str; raw CDR bytes for other types (or ``decode=False``).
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
            decoder = DECODERS.get(type_name) if decode else None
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
                lab, shape, start, n = layout(raw)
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

    def close(self) -> None:
        """Release the file's bytes (the reader is unusable afterwards)."""
        self._buf = b''
        self._buffers = []
        self._index = []

    def __enter__(self) -> RunReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
