"""The metadata of a bag: `metadata.yaml` (rosbag2 version 9) and the run record `ftc_run`.

- `metadata.yaml` is what rosbag2 writes beside the MCAP file (`rosbag2_bagfile_information`:
  topics with their QoS, type hashes and message counts, start and duration, files,
  `custom_data`); the writer writes it when a bag is opened and again when it is closed, the
  recovery rebuilds it from what the file holds.
- The `ftc_run` record (RUN_RECORD, an MCAP metadata record, also the bag's `custom_data`): the
  launcher's description of the run (scenario, controller, gains, clock mode, ...) plus the
  recorder's own facts; MCAP metadata maps strings to strings, so values that are not strings
  are JSON.
"""
from __future__ import annotations

import json
import os
import socket
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from ftc_bag.layout import METADATA_VERSION, ROS_DISTRO, RUN_RECORD, STORAGE_IDENTIFIER

if TYPE_CHECKING:  # pragma: no cover - typing only, ftc_bag.writing imports this module
    from ftc_bag.writing import TopicInfo

def run_metadata(user: str | Mapping[str, Any] | None = None, **facts: Any) -> dict[str, str]:
    """The `ftc_run` record: the launcher's metadata plus what the recorder knows.

    `user` is a JSON object (string or mapping: scenario, controller, gains, presets, clock mode,
    model parameters, project version, ...); `facts` are the recorder's own (start time, topics,
    ...). MCAP metadata maps strings to strings: string values are kept, other values are
    written as JSON. The recorder's facts do not override the launcher's keys of the same name.
    Raises ValueError when `user` is not a JSON object.
    """
    if user is None or user == '':
        user = {}
    if isinstance(user, str):
        try:
            user = json.loads(user)
        except json.JSONDecodeError as err:
            raise ValueError(f'not valid JSON: {err}') from None
    if not isinstance(user, dict):
        raise ValueError(f'must be a JSON object, got {type(user).__name__}')
    merged = {**facts, **user}
    return {str(k): v if isinstance(v, str) else json.dumps(v, sort_keys=True)
            for k, v in merged.items()}

def decode_run_metadata(record: Mapping[str, str]) -> dict[str, Any]:
    """Inverse of run_metadata for reading: JSON values decoded, plain strings kept."""
    out: dict[str, Any] = {}
    for key, value in record.items():
        try:
            out[key] = json.loads(value)
        except (TypeError, ValueError):
            out[key] = value
    return out


def read_run_record(directory: str | os.PathLike[str]) -> dict[str, Any]:
    """The decoded `ftc_run` record of the bag directory `directory`: the recorder's MCAP
    metadata record, else metadata.yaml's custom_data; {} when neither is readable (the record
    is optional)."""
    directory = Path(directory)
    record: dict[str, str] = {}
    try:
        from mcap.reader import make_reader
        for mcap_file in sorted(directory.glob('*.mcap')):
            with open(mcap_file, 'rb') as f:
                for meta in make_reader(f).iter_metadata():
                    if meta.name == RUN_RECORD:
                        record = dict(meta.metadata)
    except Exception:  # noqa: BLE001 (metadata is optional; the messages were read)
        record = {}
    if not record:
        try:
            info = yaml.safe_load((directory / 'metadata.yaml').read_text())
            record = dict(info['rosbag2_bagfile_information'].get('custom_data') or {})
        except Exception:  # noqa: BLE001
            record = {}
    return decode_run_metadata(record)


def host_facts() -> dict[str, str]:
    """What the recorder knows of where it runs (for the ftc_run record)."""
    return {'host': socket.gethostname(), 'python': sys.version.split()[0]}


def bag_metadata(relative_file: str, topics: Sequence[TopicInfo], start_ns: int, end_ns: int,
                 custom_data: Mapping[str, str] | None) -> dict[str, Any]:
    """`rosbag2_bagfile_information` of a one-file bag: `topics` are the writer's TopicInfo
    (name, type, serialization_format, offered_qos_profiles, type_hash, count), times in ns."""
    count = sum(t.count for t in topics)
    start = start_ns if count else 0
    duration = max(0, end_ns - start_ns) if count else 0
    return {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.type,
                                'serialization_format': t.serialization_format,
                                'offered_qos_profiles': list(t.offered_qos_profiles),
                                'type_description_hash': t.type_hash},
             'message_count': t.count}
            for t in topics],
        'compression_format': '',       # MCAP compresses chunks itself (storage compression)
        'compression_mode': '',
        'relative_file_paths': [relative_file],
        'files': [{'path': relative_file,
                   'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration},
                   'message_count': count}],
        'custom_data': dict(custom_data) if custom_data else {},
        'ros_distro': ROS_DISTRO,
    }


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(text, encoding='utf-8')
    os.replace(tmp, path)


def write_metadata_yaml(directory: str | os.PathLike[str], info: Mapping[str, Any]) -> None:
    """Write `info` (bag_metadata) as the directory's metadata.yaml, atomically."""
    text = yaml.safe_dump({'rosbag2_bagfile_information': info}, default_flow_style=False,
                          sort_keys=False)
    _write_text_atomic(Path(directory) / 'metadata.yaml', text)


def claimed_count(directory: str | os.PathLike[str]) -> int | None:
    """message_count of the bag's metadata.yaml, None when it cannot be read."""
    try:
        info = yaml.safe_load((Path(directory) / 'metadata.yaml').read_text())
        return int(info['rosbag2_bagfile_information']['message_count'])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return None
