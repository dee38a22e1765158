"""``pc-robust reindex``: turn a run cut off by a crash into a complete rosbag2 run.

The counterpart of ``ros2 bag reindex``. A run whose MCAP file was cut off (a
SIGKILL, a power cut) has no summary, no indexes, no footer and no
``metadata.yaml``; most readers refuse it. :func:`reindex` reads every message of
every complete chunk (:class:`~pc_robust_ros.runs.reader.RunReader`), writes them
with the original schemas, channels, times, sequence numbers and metadata records
to a new MCAP file through ``mcap.writer`` (summary, chunk and message indexes,
footer), verifies it message by message, and only then puts it in place:

- the original file is kept beside it as ``<file>.orig`` (or removed, on request,
  after the new file is verified); nothing is deleted before that;
- ``metadata.yaml`` is written with the true counts and times;
- the new file holds a metadata record :data:`~pc_robust_ros.runs.schema.REINDEX_RECORD`,
  so that readers say "reindexed";
- a second run on a complete run is a no-op.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType, Writer

from .bag import BagTopic, bag_metadata, fsync_directory, write_metadata_yaml
from .errors import RunLogError
from .reader import RunReader
from .schema import METADATA_FILE, REINDEX_RECORD

__all__ = ['ReindexResult', 'reindex', 'ORIGINAL_SUFFIX']

#: The suffix of the cut-off original kept beside the rebuilt file.
ORIGINAL_SUFFIX = '.orig'
_CHUNK_SIZE = 4 * 1024 * 1024


@dataclass(frozen=True)
class ReindexResult:
    """What :func:`reindex` did.

    Attributes
    ----------
    directory, mcap
        The run directory and its MCAP file.
    action
        ``'rebuilt'`` (a cut-off file made complete), ``'metadata'`` (the file was
        complete; ``metadata.yaml`` was missing or wrong and is written) or
        ``'complete'`` (nothing to do).
    messages, chunks
        Messages in the run, and complete chunks they were recovered from.
    original_size, kept_size
        Bytes of the file before, and bytes of intact records kept from it.
    damage
        Where the original ended (:attr:`RunReader.damage` ``.where``), or None.
    original
        Where the cut-off original was kept (None when removed or not rebuilt).
    """

    directory: Path
    mcap: Path
    action: str
    messages: int
    chunks: int
    original_size: int
    kept_size: int
    damage: str | None
    original: Path | None

    def summary(self) -> str:
        """Return one line for the user."""
        if self.action == 'complete':
            return (f'{self.directory}: already complete ({self.messages} messages, '
                    f'{METADATA_FILE} agrees): nothing to do')
        if self.action == 'metadata':
            return (f'{self.directory}: the file is complete ({self.messages} messages); '
                    f'{METADATA_FILE} written')
        kept = (f'original kept as {self.original.name}' if self.original is not None
                else 'original removed after verification')
        return (f'{self.directory}: cut off ({self.damage}) at {self.original_size} bytes; '
                f'rebuilt {self.mcap.name} with the {self.messages} messages of its '
                f'{self.chunks} complete chunks ({self.kept_size} bytes of intact records); '
                f'{METADATA_FILE} written; {kept}')


def _directory(path: Path) -> Path:
    if path.is_file():
        return path.parent
    if not path.is_dir():
        raise RunLogError(path, 'no such run directory or MCAP file')
    return path


def _bag_topics(reader: RunReader) -> list[BagTopic]:
    topics = []
    for info in reader.topics.values():
        topics.append(BagTopic(info.name, info.type, info.qos,
                               info.channel_metadata.get('topic_type_hash', ''), info.count))
    return topics


def _custom_data(reader: RunReader, directory: Path) -> dict[str, str]:
    if reader.bag_metadata and isinstance(reader.bag_metadata.get('custom_data'), dict):
        return {str(k): str(v) for k, v in reader.bag_metadata['custom_data'].items()}
    design = reader.metadata.get('run', {}).get('design')
    if design is not None:
        try:
            design = str(yaml.safe_load(design))
        except yaml.YAMLError:
            pass
    return {'design': design or directory.name}


def _metadata_info(reader: RunReader, directory: Path, file_name: str) -> dict[str, Any]:
    return bag_metadata(file_name, _bag_topics(reader), reader.start_ns, reader.end_ns,
                        _custom_data(reader, directory))


def _write_metadata(directory: Path, info: dict[str, Any]) -> None:
    try:
        write_metadata_yaml(directory, info)
    except OSError as exc:
        raise RunLogError(directory / METADATA_FILE,
                          f'cannot be written: {exc.strerror or exc}') from None


def _write(reader: RunReader, target: Path, record: dict[str, str]) -> None:
    """Write every message and record of ``reader`` to a new MCAP file ``target``."""
    with open(target, 'xb') as f:
        w = Writer(f, chunk_size=_CHUNK_SIZE, compression=CompressionType.NONE)
        profile, library = reader.header or ('ros2', '')
        w.start(profile, library)
        schema_ids = {sid: w.register_schema(s.name, s.encoding, s.data)
                      for sid, s in reader.schemas.items()}
        channel_ids = {cid: w.register_channel(c.topic, c.message_encoding,
                                               schema_ids.get(c.schema_id, 0), c.metadata)
                       for cid, c in reader.channels.items()}
        for name, data in reader.metadata.items():
            if name not in ('rosbag2', REINDEX_RECORD):
                w.add_metadata(name, data)
        w.add_metadata(REINDEX_RECORD, record)
        for m in reader.raw_messages():
            w.add_message(channel_ids[m.channel_id], m.log_time, m.data, m.publish_time,
                          m.sequence)
        w.add_metadata('rosbag2', {'serialized_metadata': yaml.safe_dump(
            _metadata_info(reader, target.parent, target.name.removesuffix('.tmp')),
            sort_keys=False)})
        w.finish()
        f.flush()
        os.fsync(f.fileno())


def _verify(reader: RunReader, target: Path) -> None:
    """Raise RunLogError unless ``target`` is complete and holds exactly reader's messages."""
    new = RunReader(target)
    if new.truncated:
        raise RunLogError(target, 'the rebuilt file is not complete; the original is kept')
    old_msgs = [(reader.channels[m.channel_id].topic, m.log_time, m.publish_time, m.sequence,
                 m.data) for m in reader.raw_messages()]
    new_msgs = [(new.channels[m.channel_id].topic, m.log_time, m.publish_time, m.sequence,
                 m.data) for m in new.raw_messages()]
    if old_msgs != new_msgs or new.metadata.get('seed') != reader.metadata.get('seed'):
        raise RunLogError(target, 'the rebuilt file differs from the messages recovered; the '
                                  'original is kept')


def reindex(path: str | os.PathLike[str], *, keep_original: bool = True,
            salvage: bool = False) -> ReindexResult:
    """Make a run complete: rebuild a cut-off MCAP file, write ``metadata.yaml``.

    Parameters
    ----------
    path
        The run directory (or its MCAP file).
    keep_original
        Keep the cut-off file as ``<file>.orig`` (default); False removes it once the
        rebuilt file is verified.
    salvage
        Also rebuild a *corrupt* file from its records before the damage (without it,
        a corrupt file is an error and nothing changes).

    Returns
    -------
    ReindexResult

    Raises
    ------
    RunLogError
        If the path holds no run, the file is corrupt (without ``salvage``), or the
        rebuilt file does not verify; the run is then left as it was.
    """
    directory = _directory(Path(path))
    reader = RunReader(path, salvage=salvage)
    mcap = reader.path
    size = mcap.stat().st_size
    if not reader.truncated:
        mismatch = any(n.kind == 'bag_metadata' for n in reader.notes)
        if reader.bag_metadata is not None and not mismatch:
            return ReindexResult(directory, mcap, 'complete', reader.message_count,
                                 reader.chunks, size, size, None, None)
        _write_metadata(directory, _metadata_info(reader, directory, mcap.name))
        return ReindexResult(directory, mcap, 'metadata', reader.message_count, reader.chunks,
                             size, size, None, None)
    damage = reader.damage
    assert damage is not None
    record = {'original_size': str(size), 'kept_size': str(damage.offset),
              'messages': str(reader.message_count), 'chunks': str(damage.chunks),
              'damage': f'{damage.kind}: {damage.where}',
              'time': time.strftime('%Y-%m-%dT%H:%M:%S%z')}
    tmp = mcap.with_name(mcap.name + '.tmp')
    original = mcap.with_name(mcap.name + ORIGINAL_SUFFIX)
    if original.exists():
        raise RunLogError(original, 'exists already: move it away before reindexing again')
    try:
        tmp.unlink(missing_ok=True)
        _write(reader, tmp, record)
        _verify(reader, tmp)
        # The original stays until the rebuilt file is complete and verified.
        os.link(mcap, original)
        os.replace(tmp, mcap)
        fsync_directory(directory)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise RunLogError(mcap, f'cannot rebuild the file: {exc.strerror or exc}; the original '
                                'is unchanged') from None
    except RunLogError:
        tmp.unlink(missing_ok=True)
        raise
    rebuilt = RunReader(mcap)
    _write_metadata(directory, _metadata_info(rebuilt, directory, mcap.name))
    kept: Path | None = original
    if not keep_original:
        original.unlink()
        fsync_directory(directory)
        kept = None
    return ReindexResult(directory, mcap, 'rebuilt', rebuilt.message_count, damage.chunks, size,
                         damage.offset, damage.where, kept)
