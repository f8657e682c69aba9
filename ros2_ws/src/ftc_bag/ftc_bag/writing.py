"""rosbag2 bags in MCAP storage, written as `ros2 bag record -s mcap` writes them.

A bag is a directory `<name>/` holding `metadata.yaml` and `<name>_0.mcap` (ftc_bag.layout):

- MCAP header profile `ros2`; one schema per message type (name `pkg/msg/Type`, encoding
  `ros2msg`, data = the full message definition of ftc_bag.type_registry.TypeCatalog); one
  channel per topic (message encoding `cdr`, metadata `offered_qos_profiles` = the YAML list
  rosbag2 writes, and `topic_type_hash` = the RIHS01 type hash); messages with log_time and
  publish_time in ns.
- Chunks are closed by size (`chunk_size`) and by time: at least once every `chunk_interval`
  seconds of wall time (`write` checks it, and the caller's timer calls `tick` when no message
  comes), and the file is flushed to the OS at each close, so a process killed with SIGKILL
  leaves every closed chunk on disk. `ftc_bag.recovery.recover(path)` then verifies it (chunk
  CRCs) and rebuilds a complete file (summary, footer, `rosbag2` record) and `metadata.yaml`
  from what it holds.
- On `close()`: the `rosbag2` metadata record (key `serialized_metadata`, the bag's metadata as
  YAML, as rosbag2's MCAP plugin writes it in `update_metadata`), the MCAP summary (schemas,
  channels, statistics, chunk and metadata indexes, summary offsets), the footer, and
  `metadata.yaml` (version 9, the Jazzy format) with the message counts.
- `metadata.yaml` is written when the bag is opened (no messages yet) and rewritten at the end.
- `add_metadata(name, mapping)` writes an MCAP metadata record (e.g. `ftc_run`, see
  ftc_bag.metadata.run_metadata); it is written at once (outside chunks), so it survives a kill.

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
"""
import os
import struct
import time
import zlib
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import yaml
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, MessageIndex,
                          Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)

from ftc_bag.layout import MCAP_MAGIC, PRESETS, ROSBAG2_RECORD, BagError, package_version
from ftc_bag.metadata import bag_metadata, write_metadata_yaml
from ftc_bag.qos import qos_yaml
from ftc_bag.type_registry import TypeCatalog


@dataclass
class TopicInfo:
    """A topic of the bag being written (a channel) and its messages so far."""
    name: str
    type: str
    channel_id: int
    offered_qos_profiles: list[dict[str, Any]]
    type_hash: str
    serialization_format: str = 'cdr'
    count: int = 0


_MESSAGE_HEADER = struct.Struct('<BQHIQQ')  # opcode, record length, channel, sequence, times


def record_bytes(record: Any) -> bytes:
    """The bytes of one mcap record (opcode, length, body)."""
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

    def __init__(self, stream: BinaryIO, chunk_size: int, compression: str, profile: str,
                 library: str) -> None:
        self._compress: Callable[[bytes], bytes] | None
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
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk = bytearray()
        self._index: defaultdict[int, list[tuple[int, int]]] = defaultdict(list)
        self._chunk_start_time: int | None = None
        self._chunk_end_time = 0
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: defaultdict[int, int] = defaultdict(int)
        self._start_time: int | None = None
        self._end_time = 0
        self._metadata_count = 0
        self._out.write(MCAP_MAGIC)
        self._out.write(record_bytes(Header(profile=profile, library=library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas[schema.id] = schema
        self._chunk += record_bytes(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Mapping[str, str]) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=dict(metadata))
        self._channels[channel.id] = channel
        self._chunk += record_bytes(channel)
        return channel.id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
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

    def close_chunk(self) -> None:
        """Write the open chunk and its message indexes (nothing if it holds no message)."""
        if not self._index:
            return
        raw = bytes(self._chunk)
        data = self._compress(raw) if self._compress is not None else raw
        chunk = Chunk(compression=self._compression, data=data,
                      message_start_time=self._chunk_start_time or 0,   # set: a message is in
                      message_end_time=self._chunk_end_time,
                      uncompressed_crc=zlib.crc32(raw), uncompressed_size=len(raw))
        chunk_bytes = record_bytes(chunk)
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

    def flush(self) -> None:
        self.close_chunk()
        self._out.flush()

    @property
    def counts(self) -> defaultdict[int, int]:
        """Messages written so far, by channel id."""
        return self._counts

    @property
    def chunk_count(self) -> int:
        return len(self._chunk_indexes)

    @property
    def time_range(self) -> tuple[int, int]:
        """(first, last) log_time of the messages so far in ns, (0, 0) when none."""
        starts = [t for t in (self._start_time, self._chunk_start_time) if t is not None]
        if not starts:
            return 0, 0
        return min(starts), max(self._end_time, self._chunk_end_time)

    def add_metadata(self, name: str, mapping: Mapping[str, str]) -> None:
        offset = self._out.tell()
        data = record_bytes(Metadata(name=name, metadata=dict(mapping)))
        self._out.write(data)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(data), name=name))
        self._metadata_count += 1

    def finish(self) -> None:
        """Last chunk, data end, summary (schemas, channels, statistics, chunk and metadata
        indexes), summary offsets, footer and closing magic."""
        self.close_chunk()
        self._out.write(record_bytes(DataEnd(data_section_crc=0)))
        summary_start = self._out.tell()
        builder = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode: int, records: Iterable[Any]) -> None:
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
        self._out.write(record_bytes(Footer(summary_start=summary_start,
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

    def __init__(self, path: str | os.PathLike[str], storage_preset: str = 'none',
                 chunk_interval: float = 1.0, catalog: TypeCatalog | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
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
        self.topics: dict[str, TopicInfo] = {}         # name -> TopicInfo
        self._by_channel: dict[int, TopicInfo] = {}    # channel id -> TopicInfo
        self._schemas: dict[str, int] = {}             # type name -> schema id
        self.custom_data: dict[str, str] = {}
        self.start_ns = 0
        self.end_ns = 0
        self._chunks_closed = 0
        self._file: BinaryIO | None = None
        self._writer: McapStream | None = None
        self._last_close = 0.0

    # -- life cycle --------------------------------------------------------------------------
    @property
    def mcap_path(self) -> Path:
        return self.path / self.relative_file

    @property
    def is_open(self) -> bool:
        return self._writer is not None

    def open(self, exist_ok: bool = False, library: str | None = None) -> None:
        if self.path.exists() and not exist_ok:
            raise BagError(f'{self.path} already exists; refusing to overwrite a bag '
                           '(choose another output or remove it)')
        try:
            self.path.mkdir(parents=True, exist_ok=exist_ok)
            self._file = file = open(self.mcap_path, 'xb' if not exist_ok else 'wb')
        except OSError as err:
            raise BagError(f'cannot create {self.mcap_path}: {err.strerror}') from None
        lib = library or (f'ftc_recorder-{package_version("ftc_recorder")} '
                          f'(mcap-python {package_version("mcap")} records)')
        self._writer = McapStream(file, self._chunk_size, self._compression,
                                  profile='ros2', library=lib)
        file.flush()
        self._last_close = self._clock()
        self.write_metadata_yaml()

    def close(self) -> None:
        """Finalise: last chunk, `rosbag2` record, summary, footer, metadata.yaml."""
        if self._writer is None or self._file is None:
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
    def _schema_id(self, type_name: str, definition: str, encoding: str = 'ros2msg') -> int:
        assert self._writer is not None, 'the bag is not open'
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding=encoding, data=definition.encode())
        return self._schemas[type_name]

    def add_topic(self, topic: str, type_name: str,
                  offered_qos_profiles: Iterable[dict[str, Any]] = (),
                  type_hash: str | None = None, definition: str | None = None,
                  serialization_format: str = 'cdr') -> int:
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
        assert self._writer is not None, 'the bag is not open'
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=serialization_format, schema_id=schema_id,
            metadata={'offered_qos_profiles': qos_yaml(profiles), 'topic_type_hash': type_hash})
        info = TopicInfo(topic, type_name, channel_id, profiles, type_hash, serialization_format)
        self.topics[topic] = info
        self._by_channel[channel_id] = info
        return channel_id

    def write(self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None,
              sequence: int = 0) -> None:
        """Add one serialized message (log_time, publish_time in ns; sequence as uint32)."""
        assert self._writer is not None, 'the bag is not open'
        self._writer.add_message(channel_id, log_time, data,
                                 log_time if publish_time is None else publish_time,
                                 sequence & 0xFFFFFFFF)
        if self._clock() - self._last_close >= self.chunk_interval:
            self.flush()

    def tick(self) -> None:
        """Close the open chunk if it is older than chunk_interval (call from a timer)."""
        if self._writer is not None and self._clock() - self._last_close >= self.chunk_interval:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk now and hand everything written so far to the OS."""
        assert self._writer is not None, 'the bag is not open'
        self._writer.flush()
        self._last_close = self._clock()

    @property
    def chunks_closed(self) -> int:
        return self._writer.chunk_count if self._writer is not None else self._chunks_closed

    def add_metadata(self, name: str, mapping: Mapping[Any, Any]) -> None:
        """An MCAP metadata record {str: str}, written at once (survives a kill)."""
        assert self._writer is not None and self._file is not None, 'the bag is not open'
        self._writer.add_metadata(name, {str(k): str(v) for k, v in mapping.items()})
        self._file.flush()

    # -- metadata ----------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        return sum(self._writer.counts.values()) if self._writer is not None else \
            sum(t.count for t in self.topics.values())

    def topic_counts(self) -> dict[str, int]:
        """{topic: messages written so far}."""
        if self._writer is None:
            return {name: t.count for name, t in self.topics.items()}
        counts = self._writer.counts
        return {name: counts.get(t.channel_id, 0) for name, t in self.topics.items()}

    def _update_counts(self) -> None:
        if self._writer is not None:
            for info in self.topics.values():
                info.count = self._writer.counts.get(info.channel_id, 0)
            self.start_ns, self.end_ns = self._writer.time_range

    def bag_metadata(self) -> dict[str, Any]:
        self._update_counts()
        return bag_metadata(self.relative_file, list(self.topics.values()),
                             self.start_ns, self.end_ns, self.custom_data)

    def write_metadata_yaml(self) -> None:
        write_metadata_yaml(self.path, self.bag_metadata())

