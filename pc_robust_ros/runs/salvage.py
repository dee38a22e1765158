"""Reading what a run file's records hold, whether it is complete, cut off or damaged.

Two paths collect a file's records into :class:`Contents`:

- :func:`read_complete`: a file with a footer and a summary, through mcap's seeking
  reader;
- :func:`read_stream`: a file cut off by a crash (no summary) or damaged, through
  mcap's stream reader over its intact prefix. Where that prefix ends is found by
  :func:`frame`, which walks only the record framing (an opcode and a length per
  record, ``mcap.opcode.Opcode``); the records themselves are parsed by the library.
  A file that simply ends early is *cut off* (a :class:`Damage` of kind ``'cut'``);
  one whose records break before its end is *corrupt*, raised as
  :class:`RunCorruptError` unless salvaged up to the damage.

:class:`~pc_robust_ros.runs.reader.RunReader` chooses the path and describes the result.
"""

from __future__ import annotations

import io
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, NamedTuple

from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.records import Statistics as McapStatistics
from mcap.stream_reader import MAGIC_SIZE, CRCValidationError, StreamReader, breakup_chunk
from mcap.writer import MCAP0_MAGIC

from .errors import RunLogError

__all__ = ['Contents', 'Damage', 'RawMessage', 'RunCorruptError', 'BROKEN', 'MCAP0_MAGIC',
           'MAGIC_SIZE', 'read_complete', 'read_stream', 'frame']

#: Exceptions of the mcap library and of struct that mean "this record is broken".
BROKEN = (McapError, CRCValidationError, struct.error, UnicodeDecodeError, ValueError,
           IndexError)



class RunCorruptError(RunLogError):
    """A file whose records break before its end: not a cut-off, damage.

    Attributes
    ----------
    offset
        Bytes of intact records from the start of the file (before the damage).
    """

    def __init__(self, path: str | os.PathLike[str], reason: str, offset: int) -> None:
        self.offset = offset
        super().__init__(path, reason)


@dataclass(frozen=True)
class Damage:
    """Why a file's records end before its footer, and where.

    Attributes
    ----------
    kind
        ``'cut'`` (the file ends early: a crash) or ``'corrupt'`` (salvaged up to damage).
    where
        ``'before the first record'``, ``'no summary'``, ``'in the summary'``,
        ``'incomplete record'``, ``'zeros'``, ``'closing magic'`` or, for damage,
        what broke.
    offset
        Bytes of intact records kept, from the start of the file.
    size
        The file's size in bytes.
    chunks
        Complete chunks read.
    """

    kind: str
    where: str
    offset: int
    size: int
    chunks: int


class RawMessage(NamedTuple):
    """A message as read: its times, channel id, sequence and CDR bytes."""

    log_time: int
    channel_id: int
    publish_time: int
    sequence: int
    data: bytes


@dataclass
class Contents:
    """Everything a file's records hold, as the two reading paths collect it."""

    header: tuple[str, str] | None = None
    schemas: dict[int, Schema] | None = None
    channels: dict[int, Channel] | None = None
    metadata: dict[str, dict[str, str]] | None = None
    messages: list[RawMessage] | None = None
    chunks: int = 0
    statistics: McapStatistics | None = None
    damage: Damage | None = None

    def __post_init__(self) -> None:
        self.schemas = {} if self.schemas is None else self.schemas
        self.channels = {} if self.channels is None else self.channels
        self.metadata = {} if self.metadata is None else self.metadata
        self.messages = [] if self.messages is None else self.messages

    def take(self, record: Any) -> None:
        """Keep what a record of the data section says (chunks are broken up by the caller)."""
        if isinstance(record, Message):
            self.messages.append(RawMessage(record.log_time, record.channel_id,  # type: ignore
                                          record.publish_time, record.sequence, record.data))
        elif isinstance(record, Schema):
            self.schemas[record.id] = record  # type: ignore[index]
        elif isinstance(record, Channel):
            self.channels[record.id] = record  # type: ignore[index]
        elif isinstance(record, Metadata):
            self.metadata[record.name] = dict(record.metadata)  # type: ignore[index]
        elif isinstance(record, Header):
            self.header = (record.profile, record.library)
        elif isinstance(record, McapStatistics):
            self.statistics = record


def read_complete(f: IO[bytes], validate: bool) -> Contents:
    """Read a file that has a footer and a summary with mcap's seeking reader."""
    reader = SeekingReader(f, validate_crcs=validate, record_size_limit=None)
    summary = reader.get_summary()
    if summary is None:
        raise McapError('the file has no summary section')
    got = Contents(header=None, schemas=dict(summary.schemas),
                    channels=dict(summary.channels), statistics=summary.statistics)
    header = reader.get_header()
    got.header = (header.profile, header.library)
    for record in reader.iter_metadata():
        got.metadata[record.name] = dict(record.metadata)  # type: ignore[index]
    for _, channel, m in reader.iter_messages(log_time_order=False):
        got.messages.append(RawMessage(m.log_time, channel.id, m.publish_time,  # type: ignore
                                     m.sequence, m.data))
    got.chunks = len(summary.chunk_indexes)
    return got


#: The framing of every MCAP record: opcode (uint8) and content length (uint64).
_HEAD = struct.Struct('<BQ')


def frame(data: bytes) -> tuple[int, str, bool]:
    """Walk the record framing (opcode, length) of a file; return where intact records end.

    Returns the end offset of the last complete top-level record, why the walk
    stopped (``''`` at the footer, ``'end'``, ``'zeros'``, ``'opcode 0'`` or
    ``'incomplete record'``) and whether the data-end record was passed.
    """
    pos, size, in_summary = MAGIC_SIZE, len(data), False
    while pos < size:
        if size - pos < _HEAD.size:
            return pos, 'incomplete record', in_summary
        op, length = _HEAD.unpack_from(data, pos)
        if op == 0:
            zeros = data.count(0, pos) == size - pos
            return pos, 'zeros' if zeros else 'opcode 0', in_summary
        end = pos + _HEAD.size + length
        if end > size:
            return pos, 'incomplete record', in_summary
        pos = end
        if op == Opcode.DATA_END:
            in_summary = True
        elif op == Opcode.FOOTER:
            return pos, '', in_summary
    return pos, 'end', in_summary


def read_stream(data: bytes, path: Path, salvage: bool) -> Contents:
    """Read the intact records of a file in order, with mcap's stream reader.

    The record framing decides where the intact records end; the library parses
    them. Only complete chunks whose CRC holds are kept. A file that simply ends
    early is cut off (``damage.kind == 'cut'``); one whose records break before its
    end is corrupt, raised as :class:`RunCorruptError` unless ``salvage``.
    """
    got = Contents()
    size = len(data)
    if size < MAGIC_SIZE and MCAP0_MAGIC.startswith(data):
        got.damage = Damage('cut', 'before the first record', 0, size, 0)
        return got
    if data[:MAGIC_SIZE] != MCAP0_MAGIC:
        raise RunCorruptError(path, 'corrupt MCAP file: not an MCAP file (bad magic)', 0)
    end, stop, in_summary = frame(data)
    if stop == 'opcode 0':
        damage = f'invalid record (opcode 0x00) at byte {end}'
        if not salvage:
            raise RunCorruptError(path, f'corrupt MCAP file: {damage}', end)
    good = MAGIC_SIZE
    prefix = io.BytesIO(data[:end])
    try:
        for record in StreamReader(prefix, emit_chunks=True, record_size_limit=None).records:
            if isinstance(record, Chunk):
                for inner in breakup_chunk(record, validate_crc=True):
                    got.take(inner)
                got.chunks += 1
            else:
                got.take(record)
            good = prefix.tell()  # the end of the records read so far
    except EndOfFile:
        pass  # the intact prefix ends without a footer: a cut-off
    except BROKEN as exc:
        last = prefix.tell() >= end
        if not (last and stop in ('end', 'zeros', 'incomplete record')):
            reason = (f'a chunk CRC does not match its data (record at byte {good})'
                      if isinstance(exc, CRCValidationError) else f'{exc} (record at byte {good})')
            if not salvage:
                raise RunCorruptError(path, f'corrupt MCAP file: {reason}', good) from None
            got.damage = Damage('corrupt', reason, good, size, got.chunks)
            return got
        # The last record is complete in length but not in content (a crash left it
        # unwritten): a cut-off like any other.
        stop = 'incomplete record'
        end = good
    if stop == 'opcode 0':
        got.damage = Damage('corrupt', damage, end, size, got.chunks)
    elif stop == '':
        rest = data[end:]
        if rest != MCAP0_MAGIC:
            got.damage = Damage('cut', 'closing magic', end, size, got.chunks)
    else:
        where = {'end': 'in the summary' if in_summary else 'no summary'}.get(stop, stop)
        got.damage = Damage('cut', where, end, size, got.chunks)
    return got
