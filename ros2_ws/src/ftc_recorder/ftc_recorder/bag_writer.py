"""rosbag2 bags in MCAP storage, written as `ros2 bag record -s mcap` writes them (no rclpy here).

A bag is a directory `<name>/` holding `metadata.yaml` and `<name>_0.mcap`:

- MCAP header profile `ros2`; one schema per message type (name `pkg/msg/Type`, encoding
  `ros2msg`, data = the full message definition: the type's own text, then every dependency after
  a line of 80 `=` and a `MSG: pkg/Type` line, as rosbag2 concatenates them); one channel per
  topic (message encoding `cdr`, metadata `offered_qos_profiles` = the YAML list rosbag2 writes,
  and `topic_type_hash` = the RIHS01 type hash); messages with log_time and publish_time in ns.
- Chunks are closed by size (`chunk_size`) and by time: at least once every `chunk_interval`
  seconds of wall time (`write` checks it, and the caller's timer calls `tick` when no message
  comes), and the file is flushed to the OS at each close, so a process killed with SIGKILL
  leaves every closed chunk on disk. `recover(path)` then verifies it (chunk CRCs) and rebuilds
  a complete file (summary, footer, `rosbag2` record) and `metadata.yaml` from what it holds.
- On `close()`: the `rosbag2` metadata record (key `serialized_metadata`, the bag's metadata as
  YAML, as rosbag2's MCAP plugin writes it in `update_metadata`), the MCAP summary (schemas,
  channels, statistics, chunk and metadata indexes, summary offsets), the footer, and
  `metadata.yaml` (version 9, the Jazzy format) with the message counts.
- `metadata.yaml` is written when the bag is opened (no messages yet) and rewritten at the end.
- `add_metadata(name, mapping)` writes an MCAP metadata record (e.g. `ftc_run`, see
  `run_metadata`); it is written at once (outside chunks), so it survives a kill.

Writer choice: the `mcap` library, not rosbags' Writer, on the two hard requirements.
(1) Nothing lost after a kill: a chunk must close on time. rosbags' writer closes chunks only at
1 MiB, with no call to close one, names the file `<name>.mcap` and cannot add MCAP metadata
records; mcap's records and layout give all of it. (2) Nothing lost at full rate: mcap's
`Writer.add_message` costs 15-20 us per message in the recorder's process (a dataclass, a
message-index object and 8 small buffer writes), a third of the recorder's budget per message,
so `McapStream` below keeps mcap's record classes for every record (schemas, channels, chunks,
message and chunk indexes, metadata, statistics, summary offsets, footer) and appends a message
to the open chunk with one struct pack (about 2 us). The layout is mcap's Writer's (schemas and
channels inside the first chunk that follows their registration, repeated in the summary; chunk
CRCs; message indexes after each chunk). rosbags is used for what it does well: its typestore
generates the message definitions and type hashes, and it reads the bags back in the tests.

Message definitions come from rosbags' typestore `Stores.ROS2_JAZZY`; a type it does not know
(the project's `ftc_interfaces`) is registered from the installed `.msg` files under
`<prefix>/share/<package>/msg/`, searched in `AMENT_PREFIX_PATH` and `sys.prefix`.
"""
import io
import json
import os
import re
import shutil
import socket
import struct
import sys
import time
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import zlib
from collections import defaultdict

import yaml
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message,
                          MessageIndex, Metadata, MetadataIndex, Schema, Statistics,
                          SummaryOffset)
from mcap.stream_reader import breakup_chunk

METADATA_VERSION = 9          # rosbag2 Jazzy
ROS_DISTRO = 'jazzy'
STORAGE_IDENTIFIER = 'mcap'
MCAP_MAGIC = b'\x89MCAP0\r\n'
ROSBAG2_RECORD = 'rosbag2'
RUN_RECORD = 'ftc_run'
RECORDING_RECORD = 'ftc_recording'
DELIMITER = '=' * 80 + '\n'

# storage_preset -> (compression, chunk size in bytes); names as rosbag2's MCAP plugin.
# rosbag2's default chunk size is the C++ writer's 768 KiB. 'fastwrite' (no chunks) is not
# offered: without chunks there is nothing to close in time (see module docstring).
PRESETS = {
    'none': ('', 768 * 1024),
    'zstd_fast': ('zstd', 768 * 1024),
    'zstd_small': ('zstd', 4 * 1024 * 1024),
}


class BagError(Exception):
    """A bag that cannot be written or recovered; the message says which path and why."""


def package_version(name):
    try:
        return version(name)
    except PackageNotFoundError:
        return 'unknown'


# ---------------------------------------------------------------------------------------------
# Message definitions and type hashes


class TypeCatalog:
    """Full message definitions (rosbag2's concatenated `.msg` text) and RIHS01 hashes by type.

    `definition('pkg/msg/Type') -> (text, 'RIHS01_...')`; raises KeyError naming the type when
    neither the Jazzy store nor an installed `.msg` file defines it (or one of its fields' types).
    `service_definitions('pkg/srv/Name') -> (request text, response text)`: the same full
    definitions of a service's two messages, from the installed `.srv` file (the `ros2msg`
    schemas of a service, as foxglove_bridge advertises them).
    """

    def __init__(self, prefixes=None):
        from rosbags.typesys import Stores, get_typestore
        self._store = get_typestore(Stores.ROS2_JAZZY)
        if prefixes is None:
            prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
            prefixes.append(sys.prefix)
        self._prefixes = [Path(p) for p in prefixes]
        self._loaded_packages = set()
        self._cache = {}

    def _share_dir(self, package, kind='msg'):
        for prefix in self._prefixes:
            folder = prefix / 'share' / package / kind
            if folder.is_dir():
                return folder
        return None

    def _load_package(self, package):
        """Register every .msg of `package` found in a prefix; False if none was found."""
        from rosbags.typesys import get_types_from_msg
        if package in self._loaded_packages:
            return False
        self._loaded_packages.add(package)
        folder = self._share_dir(package)
        if folder is None:
            return False
        types = {}
        for path in sorted(folder.glob('*.msg')):
            types.update(get_types_from_msg(path.read_text(), f'{package}/msg/{path.stem}'))
        known = set(self._store.fielddefs)
        self._store.register({k: v for k, v in types.items() if k not in known})
        return True

    def definition(self, type_name):
        from rosbags.typesys.base import TypesysError
        if type_name in self._cache:
            return self._cache[type_name]
        for _ in range(32):  # each missing package is loaded once, then retried
            try:
                text, _md5 = self._store.generate_msgdef(type_name, ros_version=2)
                digest = self._store.hash_rihs01(type_name)
                break
            except (KeyError, TypesysError) as err:
                found = re.search(r"([A-Za-z0-9_]+)/(?:msg/)?[A-Za-z0-9_]+", str(err))
                missing = found.group(0) if found else type_name
                package = missing.split('/')[0]
                if not self._load_package(package):
                    raise KeyError(f'no message definition for {type_name} '
                                   f'(missing {missing})') from None
        else:
            raise KeyError(f'no message definition for {type_name}')
        self._cache[type_name] = (text, digest)
        return text, digest

    def service_definitions(self, service_type):
        from rosbags.typesys import get_types_from_msg
        package, _kind, name = service_type.split('/')
        folder = self._share_dir(package, 'srv')
        path = None if folder is None else folder / f'{name}.srv'
        if path is None or not path.is_file():
            raise KeyError(f'no service definition for {service_type} (no {name}.srv installed '
                           f'in share/{package}/srv of {", ".join(map(str, self._prefixes))})')
        parts = re.split(r'^---[ \t]*$', path.read_text(), maxsplit=1, flags=re.MULTILINE)
        if len(parts) != 2:
            raise KeyError(f'no service definition for {service_type}: {path} has no --- line')
        texts = []
        for part, text in zip(('Request', 'Response'), parts):
            # Registered as a message of the package: rosbags resolves the field types of a
            # definition relative to its name's namespace (pkg/msg/).
            alias = f'{package}/msg/{name}_{part}'
            if alias not in self._store.fielddefs:
                self._store.register(get_types_from_msg(text, alias))
            texts.append(self.definition(alias)[0])
        return tuple(texts)


# ---------------------------------------------------------------------------------------------
# QoS: the YAML rosbag2 writes, and the subscription QoS that fits what publishers offer

INFINITE_NS = 0x7FFFFFFFFFFFFFFF


def _time_dict(ns):
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def qos_dict(history, depth, reliability, durability, liveliness='automatic',
             deadline_ns=INFINITE_NS, lifespan_ns=INFINITE_NS,
             liveliness_lease_duration_ns=INFINITE_NS, avoid_ros_namespace_conventions=False):
    """One offered QoS profile as rosbag2 (metadata version 9) writes it; policies as lower-case
    names (keep_last, reliable, transient_local, automatic, ...), durations in ns."""
    return {
        'history': str(history).lower(),
        'depth': int(depth),
        'reliability': str(reliability).lower(),
        'durability': str(durability).lower(),
        'deadline': _time_dict(deadline_ns),
        'lifespan': _time_dict(lifespan_ns),
        'liveliness': str(liveliness).lower(),
        'liveliness_lease_duration': _time_dict(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def qos_yaml(profiles):
    """The `offered_qos_profiles` channel metadata string (a YAML list, '' when empty)."""
    if not profiles:
        return ''
    return yaml.safe_dump(list(profiles), default_flow_style=False, sort_keys=False).strip()


def subscription_qos(offered):
    """(reliability, durability) for a recording subscription, from the offered profiles.

    Reliable when every publisher offers reliable (a best-effort subscription would then lose
    samples for nothing), best effort as soon as one publisher offers best effort (a reliable
    subscription would not match it); transient local when every publisher offers it (latched
    topics such as /ftc/active_faults: the recorder gets the current value on joining), else
    volatile (a transient-local subscription would not match a volatile publisher). The same
    rule as rosbag2's recorder.
    """
    if not offered:
        return 'reliable', 'volatile'
    reliable = all(p['reliability'] == 'reliable' for p in offered)
    latched = all(p['durability'] == 'transient_local' for p in offered)
    return ('reliable' if reliable else 'best_effort',
            'transient_local' if latched else 'volatile')


# ---------------------------------------------------------------------------------------------
# Topic selection

def _is_hidden(topic):
    return any(part.startswith('_') for part in topic.split('/') if part)


@dataclass
class TopicFilter:
    """Which topics to record: an explicit list, a regex (matched in full), or everything.

    `topics` and `regex` together record the union (as `ros2 bag record --regex` with topics);
    `exclude` (a regex matched in full) removes topics; hidden topics (a name part starting with
    '_') are recorded only when listed by name or `include_hidden` is true.
    """
    topics: tuple = ()
    regex: str = ''
    exclude: str = ''
    include_hidden: bool = False
    _regex: re.Pattern = field(init=False, repr=False, default=None)
    _exclude: re.Pattern = field(init=False, repr=False, default=None)

    def __post_init__(self):
        self.topics = tuple(t if t.startswith('/') else '/' + t for t in self.topics if t)
        self._regex = re.compile(self.regex) if self.regex else None
        self._exclude = re.compile(self.exclude) if self.exclude else None

    @property
    def record_all(self):
        return not self.topics and self._regex is None

    def wants(self, topic):
        if self._exclude is not None and self._exclude.fullmatch(topic):
            return False
        if topic in self.topics:
            return True
        if _is_hidden(topic) and not self.include_hidden:
            return False
        if self.record_all:
            return True
        return self._regex is not None and self._regex.fullmatch(topic) is not None


# ---------------------------------------------------------------------------------------------
# Run metadata

def run_metadata(user=None, **facts):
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


def decode_run_metadata(record):
    """Inverse of run_metadata for reading: JSON values decoded, plain strings kept."""
    out = {}
    for key, value in record.items():
        try:
            out[key] = json.loads(value)
        except (json.JSONDecodeError, TypeError):
            out[key] = value
    return out


# ---------------------------------------------------------------------------------------------
# The writer

@dataclass
class TopicInfo:
    name: str
    type: str
    channel_id: int
    offered_qos_profiles: list
    type_hash: str
    serialization_format: str = 'cdr'
    count: int = 0


def _bag_metadata(relative_file, topics, start_ns, end_ns, custom_data):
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


def _write_text_atomic(path, text):
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(text, encoding='utf-8')
    os.replace(tmp, path)


def write_metadata_yaml(directory, info):
    text = yaml.safe_dump({'rosbag2_bagfile_information': info}, default_flow_style=False,
                          sort_keys=False)
    _write_text_atomic(Path(directory) / 'metadata.yaml', text)


_MESSAGE_HEADER = struct.Struct('<BQHIQQ')  # opcode, record length, channel, sequence, times


def _record_bytes(record):
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


class McapStream:
    """A chunked, indexed MCAP file written to a binary stream (the mcap Writer's layout).

    Every record but Message is serialised by the `mcap` library's record classes; a message is
    appended to the open chunk with one struct pack (about 2 us instead of the 15-20 us that
    `mcap.writer.Writer.add_message` costs in the recorder's process), which is what lets the
    recorder keep up with the graph. Schemas and channels go into the chunk in which they are
    registered (so that a chunk read alone is self-describing) and are repeated in the summary;
    `flush()` closes the open chunk (with its CRC and message indexes) and flushes the stream.
    """

    def __init__(self, stream, chunk_size, compression, profile, library):
        if compression == 'zstd':
            import zstandard
            self._compress = zstandard.ZstdCompressor(level=1).compress
        elif compression == '':
            self._compress = None
        else:
            raise ValueError(f'unsupported MCAP chunk compression {compression!r}')
        self._out = stream
        self._chunk_size = chunk_size
        self._compression = compression
        self._schemas = {}
        self._channels = {}
        self._chunk = bytearray()
        self._index = defaultdict(list)
        self._chunk_start_time = None
        self._chunk_end_time = 0
        self._chunk_indexes = []
        self._metadata_indexes = []
        self._counts = defaultdict(int)
        self._start_time = None
        self._end_time = 0
        self._metadata_count = 0
        self._out.write(MCAP_MAGIC)
        self._out.write(_record_bytes(Header(profile=profile, library=library)))

    def register_schema(self, name, encoding, data):
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas[schema.id] = schema
        self._chunk += _record_bytes(schema)
        return schema.id

    def register_channel(self, topic, message_encoding, schema_id, metadata):
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=dict(metadata))
        self._channels[channel.id] = channel
        self._chunk += _record_bytes(channel)
        return channel.id

    def add_message(self, channel_id, log_time, data, publish_time, sequence=0):
        chunk = self._chunk
        self._index[channel_id].append((log_time, len(chunk)))
        chunk += _MESSAGE_HEADER.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence,
                                      log_time, publish_time)
        chunk += data
        self._counts[channel_id] += 1
        if self._chunk_start_time is None or log_time < self._chunk_start_time:
            self._chunk_start_time = log_time
        if log_time > self._chunk_end_time:
            self._chunk_end_time = log_time
        if len(chunk) >= self._chunk_size:
            self.close_chunk()

    def close_chunk(self):
        """Write the open chunk and its message indexes (nothing if it holds no message)."""
        if not self._index:
            return
        raw = bytes(self._chunk)
        data = self._compress(raw) if self._compress else raw
        chunk = Chunk(compression=self._compression, data=data,
                      message_start_time=self._chunk_start_time,
                      message_end_time=self._chunk_end_time,
                      uncompressed_crc=zlib.crc32(raw), uncompressed_size=len(raw))
        chunk_bytes = _record_bytes(chunk)
        chunk_start = self._out.tell()
        self._out.write(chunk_bytes)
        index_start = chunk_start + len(chunk_bytes)
        builder = RecordBuilder()
        offsets = {}
        for channel_id, records in self._index.items():
            offsets[channel_id] = index_start + builder.count
            MessageIndex(channel_id=channel_id, records=records).write(builder)
        indexes = builder.end()
        self._out.write(indexes)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
            chunk_start_offset=chunk_start, chunk_length=len(chunk_bytes),
            message_index_offsets=offsets, message_index_length=len(indexes),
            compression=chunk.compression, compressed_size=len(data),
            uncompressed_size=len(raw)))
        if self._start_time is None or chunk.message_start_time < self._start_time:
            self._start_time = chunk.message_start_time
        self._end_time = max(self._end_time, chunk.message_end_time)
        self._chunk = bytearray()
        self._index = defaultdict(list)
        self._chunk_start_time, self._chunk_end_time = None, 0

    def flush(self):
        self.close_chunk()
        self._out.flush()

    @property
    def counts(self):
        """Messages written so far, by channel id."""
        return self._counts

    @property
    def chunk_count(self):
        return len(self._chunk_indexes)

    @property
    def time_range(self):
        """(first, last) log_time of the messages so far in ns, (0, 0) when none."""
        starts = [t for t in (self._start_time, self._chunk_start_time) if t is not None]
        if not starts:
            return 0, 0
        return min(starts), max(self._end_time, self._chunk_end_time)

    def add_metadata(self, name, mapping):
        offset = self._out.tell()
        data = _record_bytes(Metadata(name=name, metadata=dict(mapping)))
        self._out.write(data)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(data), name=name))
        self._metadata_count += 1

    def finish(self):
        """Last chunk, data end, summary (schemas, channels, statistics, chunk and metadata
        indexes), summary offsets, footer and closing magic."""
        self.close_chunk()
        self._out.write(_record_bytes(DataEnd(data_section_crc=0)))
        summary_start = self._out.tell()
        builder = RecordBuilder()
        groups = []

        def group(opcode, records):
            start = builder.count
            for record in records:
                record.write(builder)
            groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                        group_length=builder.count - start))

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        count = sum(self._counts.values())
        group(Opcode.STATISTICS, [Statistics(
            message_count=count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=self._metadata_count, chunk_count=len(self._chunk_indexes),
            message_start_time=self._start_time or 0, message_end_time=self._end_time,
            channel_message_counts=dict(self._counts))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offsets_start = summary_start + builder.count
        for offset in groups:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, 20, summary_start, offsets_start),
                         crc)
        self._out.write(summary)
        self._out.write(_record_bytes(Footer(summary_start=summary_start,
                                             summary_offset_start=offsets_start,
                                             summary_crc=crc)))
        self._out.write(MCAP_MAGIC)
        self._out.flush()


class BagWriter:
    """One rosbag2 MCAP bag being written.

        writer = BagWriter('/data/run1', storage_preset='none', chunk_interval=1.0)
        writer.open()                                    # refuses an existing directory
        writer.add_metadata('ftc_run', run_metadata(launcher_json, start_time=...))
        cid = writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [qos_dict(...)])
        writer.write(cid, log_time_ns, cdr_bytes, publish_time_ns, sequence)
        writer.tick()                                    # from a timer: closes a chunk in time
        writer.close()                                   # summary, footer, metadata.yaml

    Not thread-safe: call it from one thread (the node's executor).
    """

    def __init__(self, path, storage_preset='none', chunk_interval=1.0, catalog=None,
                 clock=time.monotonic):
        self.path = Path(path)
        if storage_preset not in PRESETS:
            raise ValueError(f"unknown storage preset {storage_preset!r} "
                             f"(valid: {', '.join(PRESETS)})")
        if not chunk_interval > 0:
            raise ValueError(f'chunk_interval must be > 0 s, got {chunk_interval}')
        self.storage_preset = storage_preset
        self.chunk_interval = float(chunk_interval)
        self._compression, self._chunk_size = PRESETS[storage_preset]
        self._catalog = catalog
        self._clock = clock
        self.relative_file = f'{self.path.name}_0.mcap'
        self.topics = {}           # name -> TopicInfo
        self._by_channel = {}      # channel id -> TopicInfo
        self._schemas = {}         # type name -> schema id
        self.custom_data = {}
        self.start_ns = 0
        self.end_ns = 0
        self._chunks_closed = 0
        self._file = None
        self._writer = None
        self._last_close = 0.0

    # -- life cycle --------------------------------------------------------------------------
    @property
    def mcap_path(self):
        return self.path / self.relative_file

    @property
    def is_open(self):
        return self._writer is not None

    def open(self, exist_ok=False, library=None):
        if self.path.exists() and not exist_ok:
            raise BagError(f'{self.path} already exists; refusing to overwrite a bag '
                           '(choose another output or remove it)')
        try:
            self.path.mkdir(parents=True, exist_ok=exist_ok)
            self._file = open(self.mcap_path, 'xb' if not exist_ok else 'wb')
        except OSError as err:
            raise BagError(f'cannot create {self.mcap_path}: {err.strerror}') from None
        lib = library or (f'ftc_recorder-{package_version("ftc_recorder")} '
                          f'(mcap-python {package_version("mcap")} records)')
        self._writer = McapStream(self._file, self._chunk_size, self._compression,
                                  profile='ros2', library=lib)
        self._file.flush()
        self._last_close = self._clock()
        self.write_metadata_yaml()

    def close(self):
        """Finalise: last chunk, `rosbag2` record, summary, footer, metadata.yaml."""
        if self._writer is None:
            return
        self._writer.close_chunk()
        info = self.bag_metadata()
        self._writer.add_metadata(ROSBAG2_RECORD, {
            'serialized_metadata': yaml.safe_dump(info, default_flow_style=False,
                                                  sort_keys=False)})
        self._writer.finish()
        os.fsync(self._file.fileno())
        self._file.close()
        self._update_counts()
        self._chunks_closed = self._writer.chunk_count
        self._writer = self._file = None
        self.write_metadata_yaml()

    # -- content -----------------------------------------------------------------------------
    def _schema_id(self, type_name, definition, encoding='ros2msg'):
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding=encoding, data=definition.encode())
        return self._schemas[type_name]

    def add_topic(self, topic, type_name, offered_qos_profiles=(), type_hash=None,
                  definition=None, serialization_format='cdr'):
        """Register a topic (channel) and its type (schema, once per type); returns the channel
        id. `definition`/`type_hash` default to the TypeCatalog's (KeyError if unknown)."""
        if topic in self.topics:
            raise BagError(f'topic {topic} is already in the bag')
        if definition is None or not type_hash:
            if self._catalog is None:
                self._catalog = TypeCatalog()
            text, digest = self._catalog.definition(type_name)
            definition = text if definition is None else definition
            type_hash = type_hash or digest
        profiles = list(offered_qos_profiles)
        schema_id = self._schema_id(type_name, definition)
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=serialization_format, schema_id=schema_id,
            metadata={'offered_qos_profiles': qos_yaml(profiles), 'topic_type_hash': type_hash})
        info = TopicInfo(topic, type_name, channel_id, profiles, type_hash, serialization_format)
        self.topics[topic] = info
        self._by_channel[channel_id] = info
        return channel_id

    def write(self, channel_id, log_time, data, publish_time=None, sequence=0):
        """Add one serialized message (log_time, publish_time in ns; sequence as uint32)."""
        self._writer.add_message(channel_id, log_time, data,
                                 log_time if publish_time is None else publish_time,
                                 sequence & 0xFFFFFFFF)
        if self._clock() - self._last_close >= self.chunk_interval:
            self.flush()

    def tick(self):
        """Close the open chunk if it is older than chunk_interval (call from a timer)."""
        if self._writer is not None and self._clock() - self._last_close >= self.chunk_interval:
            self.flush()

    def flush(self):
        """Close the open chunk now and hand everything written so far to the OS."""
        self._writer.flush()
        self._last_close = self._clock()

    @property
    def chunks_closed(self):
        return self._writer.chunk_count if self._writer is not None else self._chunks_closed

    def add_metadata(self, name, mapping):
        """An MCAP metadata record {str: str}, written at once (survives a kill)."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in mapping.items()})
        self._file.flush()

    # -- metadata ----------------------------------------------------------------------------
    @property
    def message_count(self):
        return sum(self._writer.counts.values()) if self._writer is not None else \
            sum(t.count for t in self.topics.values())

    def topic_counts(self):
        """{topic: messages written so far}."""
        if self._writer is None:
            return {name: t.count for name, t in self.topics.items()}
        counts = self._writer.counts
        return {name: counts.get(t.channel_id, 0) for name, t in self.topics.items()}

    def _update_counts(self):
        if self._writer is not None:
            for info in self.topics.values():
                info.count = self._writer.counts.get(info.channel_id, 0)
            self.start_ns, self.end_ns = self._writer.time_range

    def bag_metadata(self):
        self._update_counts()
        return _bag_metadata(self.relative_file, list(self.topics.values()),
                             self.start_ns, self.end_ns, self.custom_data)

    def write_metadata_yaml(self):
        write_metadata_yaml(self.path, self.bag_metadata())


# ---------------------------------------------------------------------------------------------
# Recovery after a crash

def _records(data):
    """(offset, opcode, body) of every complete record after the magic, stopping at the first
    record that does not fit in the data (a file cut short by a kill)."""
    pos = len(MCAP_MAGIC)
    end = len(data)
    while pos + 9 <= end:
        opcode, length = struct.unpack_from('<BQ', data, pos)
        if pos + 9 + length > end:
            return
        yield pos, opcode, data[pos + 9:pos + 9 + length]
        pos += 9 + length
        if opcode == Opcode.FOOTER:
            return


def _parse(body, cls):
    stream = ReadDataStream(io.BytesIO(body))
    return cls.read(stream, len(body)) if cls is Message else cls.read(stream)


def _has_footer(data):
    return len(data) >= 8 + 9 + 20 + 8 and data.endswith(MCAP_MAGIC) \
        and data[-(8 + 29):-(8 + 20)][:1] == bytes([Opcode.FOOTER])


def _summary_intact(data):
    """True if the footer's summary CRC matches the summary section (a complete file)."""
    footer = Footer.read(ReadDataStream(io.BytesIO(data[-(8 + 20):-8])))
    if footer.summary_start == 0:
        return footer.summary_crc == 0 or footer.summary_crc == zlib.crc32(b'')
    if not len(MCAP_MAGIC) < footer.summary_start <= len(data) - (8 + 29):
        return False
    crc = zlib.crc32(data[footer.summary_start:-(8 + 29)])
    crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, 20, footer.summary_start,
                                 footer.summary_offset_start), crc)
    return footer.summary_crc == 0 or crc == footer.summary_crc


@dataclass
class Damage:
    """One record of the file that failed verification and was skipped."""
    offset: int               # byte offset of the record in the file
    length: int               # bytes of the record
    what: str                 # 'chunk', 'schema', ... (the record's kind)
    reason: str               # why it failed (checksum mismatch, cannot be parsed)
    messages: int             # messages it held, from its message indexes (0 when unknown)

    def describe(self):
        lost = f', {self.messages} messages lost' if self.messages else ''
        return f'{self.what} at byte {self.offset} ({self.length} bytes): {self.reason}{lost}'


@dataclass
class RecoveryReport:
    path: Path
    complete: bool            # the file was whole and verified: kept, only metadata.yaml rewritten
    messages: int             # messages in the bag now (counted from the records kept)
    chunks: int               # chunks kept (their CRC verified)
    dropped_bytes: int        # bytes after the last complete record (an unfinished chunk: lost)
    topics: dict              # topic -> message count
    damaged: list = field(default_factory=list)   # Damage of every record skipped
    claimed: int | None = None    # message_count metadata.yaml held before, None if unreadable
    orphaned: int = 0         # messages dropped: their channel or schema was in a damaged record

    @property
    def lost(self):
        """True if anything of the recording was lost: a damaged record, messages without
        their channel, or an unfinished end."""
        return bool(self.damaged) or self.orphaned > 0 or self.dropped_bytes > 0


def _claimed_count(directory):
    try:
        info = yaml.safe_load((directory / 'metadata.yaml').read_text())
        return int(info['rosbag2_bagfile_information']['message_count'])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return None


_RECORD_KINDS = {Opcode.HEADER: ('header', Header), Opcode.CHUNK: ('chunk', Chunk),
                 Opcode.SCHEMA: ('schema', Schema), Opcode.CHANNEL: ('channel', Channel),
                 Opcode.MESSAGE: ('message', Message), Opcode.METADATA: ('metadata', Metadata),
                 Opcode.MESSAGE_INDEX: ('message index', MessageIndex)}
# Records of the data section that carry nothing to keep (rebuilt on rewrite).
_SKIPPED = (Opcode.ATTACHMENT, Opcode.MESSAGE_INDEX)


def recover(path, storage_preset=None):
    """Verify a bag and make it readable again; returns a RecoveryReport.

    `path` is the bag directory (or its .mcap file); `storage_preset` of a rewritten file
    defaults to the original's compression. Every record of the MCAP file's data section is
    verified: each chunk's CRC (and its decompression), every other record by parsing it; a
    record that fails is reported (`damaged`, with the messages its message indexes say it
    held) and skipped, and the records after it are kept. An unfinished record at the end (a
    killed recorder's open chunk) is dropped (`dropped_bytes`). Kept: the schemas, channels,
    messages of every verified chunk and the metadata records (`ftc_run`, ...); the summary's
    copies of the schemas and channels stand in for those of a damaged chunk, and a message
    whose channel is lost all the same is dropped and counted (`orphaned`). A file that is
    complete (footer, summary CRC) and verifies throughout is left as it is; otherwise it is
    rewritten with its summary, footer and `rosbag2` record. `metadata.yaml` is always rebuilt
    with the counts of what is really in the file. `report.lost` says whether anything was lost.
    """
    path = Path(path)
    directory = path.parent if path.suffix == '.mcap' else path
    if path.suffix == '.mcap':
        mcap_file = path
    else:
        files = sorted(directory.glob('*.mcap'))
        if len(files) != 1:
            raise BagError(f'{directory}: expected one .mcap file, found {len(files)}')
        mcap_file = files[0]
    data = mcap_file.read_bytes()
    if not data.startswith(MCAP_MAGIC):
        raise BagError(f'{mcap_file}: not an MCAP file (bad magic)')
    claimed = _claimed_count(directory)
    complete = _has_footer(data)

    schemas, channels, metadata, messages = {}, {}, [], []
    library = 'ftc_recorder (recovered)'
    valid_end = len(MCAP_MAGIC)
    chunks = 0
    compressed = False
    damaged = []

    def take(record):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            messages.append(record)

    reached_end = False        # the data section's end (DataEnd) was reached
    after_damaged_chunk = None  # the Damage of the chunk whose message indexes follow
    for offset, opcode, body in _records(data):
        if reached_end:
            # The summary repeats the schemas and channels: they stand in for those of a
            # damaged chunk (a damaged summary only makes the file be rewritten).
            if opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                try:
                    record = _parse(body, _RECORD_KINDS[opcode][1])
                except (McapError, struct.error, ValueError, UnicodeDecodeError, EOFError):
                    continue
                (schemas if opcode == Opcode.SCHEMA else channels).setdefault(record.id, record)
            continue
        valid_end = offset + 9 + len(body)
        if opcode in (Opcode.DATA_END, Opcode.FOOTER):
            reached_end = True
            continue
        if opcode != Opcode.MESSAGE_INDEX:
            after_damaged_chunk = None
        what, cls = _RECORD_KINDS.get(opcode, (f'record of opcode 0x{opcode:02x}', None))
        try:
            if cls is None:
                if opcode not in _SKIPPED:
                    raise McapError('unknown record opcode')
                continue
            record = _parse(body, cls)
            if opcode == Opcode.HEADER:
                library = record.library
            elif opcode == Opcode.CHUNK:
                kept = breakup_chunk(record, validate_crc=True)
                for item in kept:
                    take(item)
                chunks += 1
                compressed = compressed or record.compression == 'zstd'
            elif opcode == Opcode.METADATA:
                if record.name != ROSBAG2_RECORD:
                    metadata.append(record)
            elif opcode == Opcode.MESSAGE_INDEX:
                if after_damaged_chunk is not None:   # what the damaged chunk held
                    after_damaged_chunk.messages += len(record.records)
            else:
                take(record)
        except (McapError, struct.error, ValueError, UnicodeDecodeError, EOFError,
                IndexError, KeyError) as err:
            reason = 'checksum mismatch' if 'crc' in str(err).lower() else \
                f'cannot be parsed ({type(err).__name__}: {str(err).strip() or "-"})'
            damaged.append(Damage(offset, len(body), what, reason, 0))
            if opcode == Opcode.CHUNK:
                after_damaged_chunk = damaged[-1]

    # Rebuild through BagWriter so that the result is exactly what a clean close writes.
    topics = {}
    for channel in sorted(channels.values(), key=lambda c: c.id):
        schema = schemas.get(channel.schema_id)
        if schema is None:
            continue
        from rosbags.rosbag2.metadata import parse_qos  # noqa: PLC0415 (rosbags is heavy)
        profiles = [qos_dict(q.history.name, q.depth, q.reliability.name, q.durability.name,
                             q.liveliness.name,
                             q.deadline.sec * 1_000_000_000 + q.deadline.nsec,
                             q.lifespan.sec * 1_000_000_000 + q.lifespan.nsec,
                             q.liveliness_lease_duration.sec * 1_000_000_000
                             + q.liveliness_lease_duration.nsec,
                             q.avoid_ros_namespace_conventions)
                    for q in parse_qos(channel.metadata.get('offered_qos_profiles', ''))]
        topics[channel.id] = (channel, schema, profiles)

    tmp_dir = directory.with_name(directory.name + '.recovering')
    if tmp_dir.exists():
        shutil.rmtree(tmp_dir)
    if storage_preset is None:
        storage_preset = 'zstd_fast' if compressed else 'none'
    writer = BagWriter(tmp_dir, storage_preset=storage_preset, chunk_interval=1e9)
    writer.relative_file = mcap_file.name
    writer.open(library=library)
    for record in metadata:
        writer.add_metadata(record.name, record.metadata)
    ids = {}
    for cid, (channel, schema, profiles) in topics.items():
        ids[cid] = writer.add_topic(channel.topic, schema.name, profiles,
                                    type_hash=channel.metadata.get('topic_type_hash', ''),
                                    definition=schema.data.decode(),
                                    serialization_format=channel.message_encoding)
    orphaned = 0    # messages whose channel or schema was in a damaged record: lost
    for message in messages:
        if message.channel_id in ids:
            writer.write(ids[message.channel_id], message.log_time, message.data,
                         message.publish_time, message.sequence)
        else:
            orphaned += 1
    for record in metadata:
        if record.name == RUN_RECORD:
            writer.custom_data = dict(record.metadata)
    writer.close()
    intact = complete and not damaged and not orphaned and _summary_intact(data)
    if not intact:
        os.replace(writer.mcap_path, mcap_file)
    # (a whole, verified file is kept byte for byte; only the rebuilt metadata.yaml is taken)
    os.replace(tmp_dir / 'metadata.yaml', directory / 'metadata.yaml')
    shutil.rmtree(tmp_dir, ignore_errors=True)
    if writer.relative_file != mcap_file.name:
        raise BagError('internal: recovered file name mismatch')
    return RecoveryReport(mcap_file, intact, writer.message_count, chunks,
                          0 if reached_end else len(data) - valid_end,
                          {t.name: t.count for t in writer.topics.values()}, damaged, claimed,
                          orphaned)


def host_facts():
    """What the recorder knows of where it runs (for the ftc_run record)."""
    return {'host': socket.gethostname(), 'python': sys.version.split()[0]}


def main(argv=None):
    """`ftc_bag_recover BAG` (or `python -m ftc_recorder.bag_writer BAG`): verify a bag and make
    it readable again (a bag left by a killed recorder, or a damaged one); exit 0 if nothing was
    lost, 1 if something was (a damaged chunk skipped, an unfinished end dropped), 2 if the bag
    cannot be read at all."""
    import argparse
    from ftc_ros_common.exit_codes import EXIT_OK, EXIT_RUN_FAILED, EXIT_USAGE
    parser = argparse.ArgumentParser(prog='ftc_bag_recover',
                                     description=main.__doc__.split('\n')[0].split(': ', 1)[1])
    parser.add_argument('bag', help='bag directory or its .mcap file')
    args = parser.parse_args(argv)
    try:
        report = recover(args.bag)
    except (BagError, OSError) as err:
        print(f'ftc_bag_recover: {err}', file=sys.stderr)
        return EXIT_USAGE
    for damage in report.damaged:
        print(f'ftc_bag_recover: {report.path}: {damage.describe()}; skipped', file=sys.stderr)
    if report.orphaned:
        print(f'ftc_bag_recover: {report.path}: {report.orphaned} messages dropped: their '
              'channel or schema was in a damaged record', file=sys.stderr)
    if report.dropped_bytes:
        print(f'ftc_bag_recover: {report.path}: {report.dropped_bytes} bytes of an unfinished '
              'record at the end dropped', file=sys.stderr)
    state = ('complete and verified (metadata.yaml rebuilt)' if report.complete else
             'recovered with losses' if report.lost else 'rewritten (nothing lost)')
    claimed = '' if report.claimed in (None, report.messages) else \
        f' (metadata.yaml claimed {report.claimed})'
    print(f'{report.path}: {state}: {report.messages} messages{claimed} in '
          f'{len(report.topics)} topics, {report.chunks} chunks kept, {len(report.damaged)} '
          f'damaged record(s) skipped, {report.dropped_bytes} bytes dropped')
    return EXIT_RUN_FAILED if report.lost else EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
