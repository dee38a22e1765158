"""Writing a run: one rosbag2 directory holding one MCAP file, written to survive a crash.

Crash safety: :meth:`RunWriter.flush` (called by the writer's timer thread every
``flush_period_s`` seconds while there is unflushed data, or by the caller) closes the
current chunk, writes it and fsyncs the file, so a crash loses at most what was
written since. ``close()`` writes the summary, the footer and ``metadata.yaml``.
"""

from __future__ import annotations

import errno
import importlib.util
import math
import os
import re
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pc_robust_ros.core.errors import ArgumentError

from .bag import BagTopic, bag_metadata, fsync_directory, write_metadata_yaml
from .cdr import encode_float64, encode_matrix, encode_string
from .errors import RunLogError
from .metadata import check_metadata
from .schema import (
    FLOAT64,
    FLOAT64_MULTIARRAY,
    GAIN_LABELS,
    MESSAGE_TYPES,
    METADATA_FILE,
    QOS_PRESETS,
    ROS_DISTRO,
    ROSBAG2_METADATA_VERSION,
    STRING,
    MessageType,
    QosProfile,
    qos_yaml,
)

__all__ = ['RunWriter']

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
    ArgumentError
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
            raise ArgumentError(f'design must be a name of letters, digits and _ . - '
                                f'(starting with a letter or digit), got {design!r}')
        if stamp is None:
            stamp = time.strftime('%Y_%m_%d-%H_%M_%S')
        if not isinstance(stamp, str) or not _NAME_RE.match(stamp):
            raise ArgumentError(f'stamp must be letters, digits and _ . -, got {stamp!r}')
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise ArgumentError(f'chunk_size must be an integer >= 1 (bytes), got {chunk_size!r}')
        kinds = {'none': CompressionType.NONE, 'lz4': CompressionType.LZ4,
                 'zstd': CompressionType.ZSTD}
        if compression not in kinds:
            raise ArgumentError(f"compression must be 'none', 'lz4' or 'zstd', got {compression!r}")
        module = {'lz4': 'lz4', 'zstd': 'zstandard'}.get(compression)
        if module is not None and importlib.util.find_spec(module) is None:
            raise ArgumentError(f'compression {compression!r} needs the {module} package, '
                                f'which is not installed')
        if flush_period_s is not None:
            try:
                period = float(flush_period_s)
            except (TypeError, ValueError):
                raise ArgumentError(f'flush_period_s must be a number of seconds or None, '
                                    f'got {flush_period_s!r}') from None
            if not (math.isfinite(period) and period > 0):
                raise ArgumentError(f'flush_period_s must be > 0 or None, got {flush_period_s!r}')
            flush_period_s = period
        records = {n: check_metadata(n, d) for n, d in (metadata or {}).items()}
        self._custom = {'design': design, **check_metadata('custom_data', custom_data or {})}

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
            fsync_directory(self.path)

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
        ArgumentError
            If the name, type, QoS or labels are malformed, or the topic exists with a
            different type or QoS.
        RunLogError
            If writing fails.
        """
        if not isinstance(name, str) or not _TOPIC_RE.match(name):
            raise ArgumentError(f'topic name must be a global ROS name like /sim/states, '
                                f'got {name!r}')
        if type not in MESSAGE_TYPES:
            raise ArgumentError(f'topic {name}: type must be one of {sorted(MESSAGE_TYPES)}, '
                                f'got {type!r}')
        if isinstance(qos, str):
            if qos not in QOS_PRESETS:
                raise ArgumentError(f'topic {name}: qos must be one of {sorted(QOS_PRESETS)} '
                                    f'or a QosProfile, got {qos!r}')
            qos = QOS_PRESETS[qos]
        elif not isinstance(qos, QosProfile):
            raise ArgumentError(f'topic {name}: qos must be a preset name or a QosProfile, '
                                f'got {qos!r}')
        lab: tuple[str, str] | None = None
        if type == FLOAT64_MULTIARRAY:
            lab = tuple(labels) if labels is not None else GAIN_LABELS  # type: ignore[assignment]
            if len(lab) != 2 or not all(isinstance(s, str) and s for s in lab):
                raise ArgumentError(f'topic {name}: labels must be two non-empty str, got {labels!r}')
        elif labels is not None:
            raise ArgumentError(f'topic {name}: labels apply to {FLOAT64_MULTIARRAY} only')
        with self._lock:
            old = self._topics.get(name)
            if old is not None:
                if (old.type.name, old.qos, old.labels) != (type, qos, lab):
                    raise ArgumentError(f'topic {name} is already registered as {old.type.name} '
                                        f'with {old.qos}')
                return name
            mtype = MESSAGE_TYPES[type]
            schema_id = self._schemas.get(type)
            if schema_id is None:
                schema_id = self._io('writing a schema', self._mcap.register_schema, type,
                                     'ros2msg', mtype.definition.encode())
                self._schemas[type] = schema_id
            channel_id = self._io('writing a channel', self._mcap.register_channel, name,
                                  'cdr', schema_id, {'offered_qos_profiles': qos_yaml(qos),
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
        ArgumentError
            If the topic is unknown or a time is not a uint64.
        RunLogError
            If writing fails, or failed before.
        """
        with self._lock:
            t = self._topics.get(topic)
            if t is None:
                raise ArgumentError(f'topic {topic!r} is not registered (add_topic first)')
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
            raise ArgumentError(f'topic {topic!r} is not registered (add_topic first)')
        if t.type.name != type:
            raise ArgumentError(f'topic {topic} carries {t.type.name}, not {type}')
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

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Write an MCAP metadata record ``name`` -> {key: value} (values as for ``metadata``).

        Raises
        ------
        ArgumentError
            If the name or a key is not a str.
        RunLogError
            If writing fails.
        """
        record = check_metadata(name, data)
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
        end = self._end_ns if self._end_ns is not None else start
        topics = [BagTopic(t.name, t.type.name, (t.qos.to_rosbag2(),), t.type.type_hash, t.count)
                  for t in self._topics.values()]
        return bag_metadata(self.mcap_path.name, topics, start, end, self._custom)

    def _write_metadata_yaml(self, info: dict[str, Any]) -> None:
        try:
            write_metadata_yaml(self.path, info)
        except OSError as exc:
            raise self._fail(exc, 'error writing metadata.yaml', self.path / METADATA_FILE
                             ) from None


def _check_time(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ArgumentError(f'{name} must be an integer number of nanoseconds, got {value!r}')
    v = int(value)
    if not 0 <= v <= _MAX_U64:
        raise ArgumentError(f'{name} must be in [0, 2**64), got {v}')
    return v
