"""Reading a run: a run directory or its MCAP file, through the ``mcap`` library.

A complete file (footer, summary and indexes, as :class:`~pc_robust_ros.runs.writer.RunWriter`
leaves it) is read with mcap's seeking reader. A file cut off by a crash has no
summary: it is read with mcap's stream reader up to its last complete chunk, and the
reader says so through :attr:`RunReader.damage` (a :class:`Damage`, never a parsed
message) and a warning that names ``pc-robust reindex``, which turns such a file into
a complete run. A corrupt file (a chunk whose CRC fails, a malformed record) raises
:class:`RunCorruptError` with the offset of the damage, or with ``salvage=True`` is
read up to it.

Float64MultiArray payloads are decoded straight into numpy arrays
(:meth:`RunReader.series`), which keeps reading as fast as the library's own plain
reader (``bench/bench_runs.py``).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import yaml
from mcap.exceptions import EndOfFile
from mcap.records import Channel, Schema
from numpy.typing import NDArray

from pc_robust_ros.core.errors import ArgumentError

from .cdr import DECODERS, layout
from .errors import MessageError, RunLogError
from .salvage import (
    BROKEN,
    MAGIC_SIZE,
    MCAP0_MAGIC,
    Contents,
    Damage,
    RawMessage,
    RunCorruptError,
    read_complete,
    read_stream,
)
from .schema import FLOAT64, FLOAT64_MULTIARRAY, METADATA_FILE, REINDEX_RECORD

__all__ = ['RunReader', 'TopicInfo', 'RunMessage', 'RawMessage', 'TopicSeries', 'Damage',
           'Note', 'RunCorruptError', 'REINDEX_HINT']

FloatArray = NDArray[np.float64]

#: What a warning about a cut-off run tells the user to do ({run}: the run's path).
REINDEX_HINT = 'run `pc-robust reindex {run}` to make it a complete rosbag2 run'


@dataclass(frozen=True)
class Note:
    """One thing the reader noticed: its kind, for code, and its text, for the user.

    ``kind`` is ``'damage'`` (the file is cut off or salvaged), ``'reindexed'``,
    ``'statistics'`` (the summary's message count differs), ``'bag_metadata'``
    (``metadata.yaml`` lists other topics or counts, or is unreadable) or ``'qos'``.
    """

    kind: str
    text: str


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


class RunReader:
    """Read a run log: a run directory or its ``.mcap`` file.

    The file is read at once. One written by :class:`~pc_robust_ros.runs.writer.RunWriter`
    and closed reads completely; one cut off by a crash reads up to its last complete
    chunk, with :attr:`damage` set and a warning that names ``pc-robust reindex``.

    Parameters
    ----------
    path
        A run directory (its ``metadata.yaml`` names the file; else its one ``.mcap``)
        or an ``.mcap`` file.
    salvage
        Read a corrupt file up to its damage (``damage.kind == 'corrupt'``) instead of
        raising :class:`RunCorruptError`.

    Attributes
    ----------
    path : pathlib.Path
        The MCAP file read.
    directory : pathlib.Path or None
        The run directory, when one was given.
    header : tuple of str
        The MCAP header's profile and library.
    damage : Damage or None
        Why and where the file ends early; None for a complete file.
    truncated : bool
        Whether the file was cut off or salvaged (``damage is not None``).
    reindexed : dict or None
        The record ``pc-robust reindex`` left in a file it rebuilt.
    notes : list of Note
        What the reader noticed (:attr:`warnings` holds their texts).
    topics : dict
        Per topic name, its :class:`TopicInfo`.
    metadata : dict
        The MCAP metadata records, name -> {key: value}.
    bag_metadata : dict or None
        The ``rosbag2_bagfile_information`` of ``metadata.yaml``, when there is one.
    chunks : int
        Complete chunks read.
    message_count, start_ns, end_ns
        Messages read, and their first and last log times (0 when none).

    Raises
    ------
    RunLogError
        If the path does not hold a readable run.
    RunCorruptError
        If the file is corrupt (a bad magic, a chunk whose CRC fails, a malformed
        record), unless ``salvage``.
    """

    def __init__(self, path: str | os.PathLike[str], *, salvage: bool = False) -> None:
        p = Path(path)
        self.notes: list[Note] = []
        self.bag_metadata: dict[str, Any] | None = None
        self.directory = p if p.is_dir() else None
        self.path = self._locate(p)
        try:
            with open(self.path, 'rb') as f:
                size = os.fstat(f.fileno()).st_size
                got = self._read(f, size, salvage)
        except OSError as exc:
            raise RunLogError(self.path, f'cannot read the run file: {exc.strerror or exc}'
                              ) from None
        self.header = got.header
        self.metadata: dict[str, dict[str, str]] = got.metadata  # type: ignore[assignment]
        self.damage = got.damage
        self.truncated = got.damage is not None
        self.chunks = got.chunks
        # Log-time order; ties in file order (sort is stable).
        self._messages = sorted(got.messages, key=lambda m: m.log_time)  # type: ignore
        self._channels = got.channels or {}
        #: The MCAP schema and channel records, by id (for tools that rewrite the file).
        self.schemas: dict[int, Schema] = got.schemas or {}
        self.channels: dict[int, Channel] = self._channels
        self._types = {cid: (got.schemas[ch.schema_id].name  # type: ignore[index]
                             if ch.schema_id in got.schemas else '')  # type: ignore[operator]
                       for cid, ch in self._channels.items()}
        self.reindexed = self.metadata.get(REINDEX_RECORD)
        self._describe(got)

    # -- reading -----------------------------------------------------------------------
    def _read(self, f: IO[bytes], size: int, salvage: bool) -> Contents:
        if size >= 16:
            f.seek(size - MAGIC_SIZE)
            if f.read(MAGIC_SIZE) == MCAP0_MAGIC:
                try:
                    f.seek(0)
                    return read_complete(f, validate=True)
                except BROKEN + (EndOfFile,):
                    # A chunk whose CRC fails, or a footer without a usable summary: read
                    # the records in order, which finds (or salvages up to) the damage.
                    pass
        f.seek(0)
        return read_stream(f.read(), self.path, salvage)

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
            except UnicodeDecodeError as exc:
                self._note('bag_metadata', f'{meta} is not UTF-8 text (byte '
                                           f'0x{exc.object[exc.start]:02x} at offset '
                                           f'{exc.start}); using the .mcap file of the '
                                           'directory')
            except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
                self._note('bag_metadata', f'{METADATA_FILE} is unreadable ({exc}); using the '
                                           '.mcap file of the directory')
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

    # -- what was read -----------------------------------------------------------------
    def _describe(self, got: Contents) -> None:
        counts: dict[int, int] = {}
        for m in self._messages:
            counts[m.channel_id] = counts.get(m.channel_id, 0) + 1
        self.topics: dict[str, TopicInfo] = {}
        for cid, ch in self._channels.items():
            type_name = self._types[cid]
            qos: tuple[dict[str, Any], ...] = ()
            text = ch.metadata.get('offered_qos_profiles', '')
            if text:
                try:
                    loaded = yaml.safe_load(text)
                    qos = tuple(loaded) if isinstance(loaded, list) else ()
                except yaml.YAMLError:
                    self._note('qos', f'topic {ch.topic}: offered_qos_profiles is not YAML')
            old = self.topics.get(ch.topic)
            count = counts.get(cid, 0) + (old.count if old else 0)
            if old is not None and old.type != type_name:
                raise RunLogError(self.path, f'topic {ch.topic} has two types: {old.type} and '
                                             f'{type_name}')
            self.topics[ch.topic] = TopicInfo(ch.topic, type_name, count, qos,
                                              dict(ch.metadata))
        self.message_count = len(self._messages)
        self.start_ns = self._messages[0].log_time if self._messages else 0
        self.end_ns = max((m.log_time for m in self._messages), default=0)
        d = self.damage
        name = self.path.name
        if d is not None:
            self._note('damage', self._damage_warning(d, name))
        stats = got.statistics
        if d is None and stats is not None and stats.message_count != self.message_count:
            self._note('statistics', f'{name}: its statistics count {stats.message_count} '
                                     f'messages, the file holds {self.message_count}')
        if self.reindexed is not None:
            r = self.reindexed
            self._note(
                'reindexed', f'reindexed: {name} was cut off at {r.get("original_size", "?")} bytes and '
                f'rebuilt by pc-robust reindex on {r.get("time", "?")}, with the '
                f'{r.get("messages", "?")} messages of its {r.get("chunks", "?")} complete '
                'chunks')
        if self.bag_metadata is not None:
            self._compare_bag_metadata(self.bag_metadata)

    def _damage_warning(self, d: Damage, name: str) -> str:
        n, k = self.message_count, d.chunks
        hint = REINDEX_HINT.format(run=self.directory or self.path)
        if d.kind == 'corrupt':
            return (f'{name} is corrupt ({d.where}); read the {d.offset} bytes before the '
                    f'damage: {n} messages from {k} complete chunks')
        if d.where == 'before the first record':
            return f'{name} is cut off before its first record; {hint}'
        if d.where == 'closing magic':
            return f'{name} is cut off in its closing magic; all {n} messages are there; {hint}'
        what = {'no summary': 'with no summary', 'in the summary': 'in its summary'}.get(
            d.where, '')
        tail = {'zeros': f'; the last {d.size - d.offset} bytes are zeros',
                'incomplete record': f'; the last {d.size - d.offset} bytes are an incomplete '
                                     'record'}.get(d.where, '')
        return (f'{name} is cut off{" " + what if what else ""}: recovered {n} messages from '
                f'{k} complete chunks{tail}; {hint}')

    def _compare_bag_metadata(self, info: Mapping[str, Any]) -> None:
        try:
            listed = {t['topic_metadata']['name']: (t['topic_metadata']['type'],
                                                    int(t['message_count']))
                      for t in info.get('topics_with_message_count') or []}
        except (KeyError, TypeError, ValueError) as exc:
            self._note('bag_metadata', f'{METADATA_FILE}: malformed topics_with_message_count '
                                       f'({exc})')
            return
        found = {t.name: (t.type, t.count) for t in self.topics.values()}
        if listed != found:
            self._note('bag_metadata', f'{METADATA_FILE} lists {listed}, the file holds {found}')
        count = info.get('message_count')
        if count != self.message_count:
            self._note('bag_metadata', f'{METADATA_FILE} says message_count {count!r}, the '
                                       f'file holds {self.message_count} messages')

    def _note(self, kind: str, text: str) -> None:
        self.notes.append(Note(kind, text))

    @property
    def warnings(self) -> list[str]:
        """Return the texts of :attr:`notes`."""
        return [n.text for n in self.notes]

    # -- reading messages -------------------------------------------------------------
    def _selected(self, topics: Iterable[str] | str | None) -> list[RawMessage]:
        if topics is None:
            return self._messages
        if isinstance(topics, str):
            topics = [topics]
        wanted = set(topics)
        unknown = wanted - set(self.topics)
        if unknown:
            raise ArgumentError(f'no such topics in {self.path.name}: {sorted(unknown)} '
                                f'(it has {sorted(self.topics)})')
        ids = {cid for cid, ch in self._channels.items() if ch.topic in wanted}
        return [m for m in self._messages if m.channel_id in ids]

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
        ArgumentError
            If a topic is not in the run.
        RunLogError
            If a payload does not decode (naming the topic and log time).
        """
        for m in self._selected(topics):
            topic, type_name = self._channels[m.channel_id].topic, self._types[m.channel_id]
            decoder = DECODERS.get(type_name) if decode else None
            if decoder is None:
                payload: Any = bytes(m.data)
            else:
                try:
                    payload = decoder(m.data)
                except MessageError as exc:
                    raise RunLogError(self.path, f'topic {topic} at log time {m.log_time} ns: '
                                                 f'{exc}') from None
            yield RunMessage(topic, m.log_time, m.publish_time, m.sequence, type_name, payload)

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
        ArgumentError
            If the topic is not in the run.
        RunLogError
            If a message does not decode, or its layout differs from the first one's
            (or from ``labels``).
        """
        selected = self._selected([topic])
        type_name = self.topics[topic].type
        log_t = np.fromiter((m.log_time for m in selected), dtype=np.int64, count=len(selected))
        pub_t = np.fromiter((m.publish_time for m in selected), dtype=np.int64,
                            count=len(selected))
        if type_name == FLOAT64_MULTIARRAY:
            values, lab = self._stack(topic, selected, labels)
            return TopicSeries(topic, type_name, log_t, pub_t, values, lab)
        if labels is not None:
            raise ArgumentError(f'labels apply to {FLOAT64_MULTIARRAY} topics; {topic} is '
                                f'{type_name}')
        items = [m.payload for m in self.messages([topic])]
        if type_name == FLOAT64:
            return TopicSeries(topic, type_name, log_t, pub_t, np.array(items, dtype=float))
        return TopicSeries(topic, type_name, log_t, pub_t, items)

    def _stack(self, topic: str, selected: list[RawMessage], labels: Sequence[str] | None
               ) -> tuple[FloatArray, tuple[str, ...] | None]:
        want = tuple(labels) if labels is not None else None
        if not selected:
            return np.empty((0,)), want
        first = selected[0]
        try:
            lab, shape, start, n = layout(first.data)
        except MessageError as exc:
            raise RunLogError(self.path, f'topic {topic} at log time {first.log_time} ns: {exc}'
                              ) from None
        if want is not None and lab != want:
            raise RunLogError(self.path, f'topic {topic}: layout labels must be {want}, got {lab}')
        # Every message of the series has the same layout, so the same bytes before its
        # values: comparing them is an exact check, much cheaper than parsing each one.
        head, size = first.data[:start], len(first.data)
        out = np.empty((len(selected), *shape))
        for i, m in enumerate(selected):
            if len(m.data) != size or m.data[:start] != head:
                try:
                    other = layout(m.data)[:2]
                except MessageError as exc:
                    raise RunLogError(self.path, f'topic {topic} at log time {m.log_time} ns: '
                                                 f'{exc}') from None
                raise RunLogError(self.path, f'topic {topic} at log time {m.log_time} ns: '
                                             f'layout {other[0]} {other[1]} differs from the '
                                             f"first message's {lab} {shape}")
            out[i] = np.frombuffer(m.data, dtype='<f8', count=n, offset=start).reshape(shape)
        return out, lab

    def raw_messages(self) -> list[RawMessage]:
        """Return every message as read (channel id, times, sequence, CDR), in log-time order."""
        return list(self._messages)

    def close(self) -> None:
        """Release the messages read (the reader is unusable afterwards)."""
        self._messages = []

    def __enter__(self) -> RunReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
