"""The rosbag2 side of a run: ``metadata.yaml`` (format version 9), written atomically.

``ros2 bag info`` and ``ros2 bag play`` read a run directory through this file; so do
rosbags and :class:`~pc_robust_ros.runs.reader.RunReader`. The run writer and
``pc-robust reindex`` both write it here.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from .schema import METADATA_FILE, ROS_DISTRO, ROSBAG2_METADATA_VERSION

__all__ = ['BagTopic', 'bag_metadata', 'write_metadata_yaml', 'fsync_directory']


@dataclass(frozen=True)
class BagTopic:
    """One topic of ``metadata.yaml``: name, type, offered QoS (rosbag2 entries), count."""

    name: str
    type: str
    offered_qos_profiles: tuple[Mapping[str, Any], ...]
    type_hash: str
    count: int


def bag_metadata(file_name: str, topics: Sequence[BagTopic], start_ns: int, end_ns: int,
                 custom_data: Mapping[str, str]) -> dict[str, Any]:
    """Return a rosbag2 ``BagMetadata`` (version 9) for one MCAP file of ``topics``."""
    count = sum(t.count for t in topics)
    duration = max(end_ns - start_ns, 0)
    return {
        'version': ROSBAG2_METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start_ns},
        'message_count': count,
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': t.name,
                'type': t.type,
                'serialization_format': 'cdr',
                'offered_qos_profiles': [dict(q) for q in t.offered_qos_profiles],
                'type_description_hash': t.type_hash,
            },
            'message_count': t.count,
        } for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [file_name],
        'files': [{
            'path': file_name,
            'starting_time': {'nanoseconds_since_epoch': start_ns},
            'duration': {'nanoseconds': duration},
            'message_count': count,
        }],
        'custom_data': dict(custom_data),
        'ros_distro': ROS_DISTRO,
    }


def fsync_directory(path: Path) -> None:
    """Make a directory's entries (a new or renamed file) durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_metadata_yaml(directory: Path, info: Mapping[str, Any]) -> Path:
    """Write ``directory/metadata.yaml`` atomically: a reader sees none or all of it.

    Raises
    ------
    OSError
        If ``metadata.yaml`` is a directory or cannot be written (the previous file, if
        any, is left as it was, and no temporary file is left behind).
    """
    text = yaml.safe_dump({'rosbag2_bagfile_information': dict(info)}, sort_keys=False,
                          default_flow_style=False)
    final = directory / METADATA_FILE
    if final.is_dir():
        raise IsADirectoryError(errno.EISDIR, 'it is a directory', str(final))
    tmp = directory / f'.{METADATA_FILE}.tmp'
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            view = memoryview(text.encode())
            while view.nbytes:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, final)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise
    fsync_directory(directory)
    return final
