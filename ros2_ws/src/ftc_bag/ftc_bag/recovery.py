"""Recovery of a bag: verify every record of its MCAP file and make it readable again.

A recorder killed with SIGKILL leaves an MCAP file without its summary and footer and with an
unfinished chunk at the end (every closed chunk is on disk: ftc_bag.writing); a damaged file has
a chunk that fails its CRC or a record that does not parse. `recover(path)` keeps every record
that verifies, says what it skipped (`RecoveryReport`), and rewrites the file through
`BagWriter`, so that the result is what a clean close writes. The command line is
`ftc_bag_recover` (ftc_bag_tools.recover).
"""
import io
import os
import shutil
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, MessageIndex, Schema
from mcap.stream_reader import breakup_chunk

from ftc_bag.layout import MCAP_MAGIC, ROSBAG2_RECORD, RUN_RECORD, BagError
from ftc_bag.metadata import claimed_count
from ftc_bag.qos import qos_dict
from ftc_bag.writing import BagWriter


def _records(data: bytes) -> Iterator[tuple[int, int, bytes]]:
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


def _parse(body: bytes, cls: Any) -> Any:
    stream = ReadDataStream(io.BytesIO(body))
    return cls.read(stream, len(body)) if cls is Message else cls.read(stream)


def _has_footer(data: bytes) -> bool:
    return len(data) >= 8 + 9 + 20 + 8 and data.endswith(MCAP_MAGIC) \
        and data[-(8 + 29):-(8 + 20)][:1] == bytes([Opcode.FOOTER])


def _summary_intact(data: bytes) -> bool:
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

    def describe(self) -> str:
        lost = f', {self.messages} messages lost' if self.messages else ''
        return f'{self.what} at byte {self.offset} ({self.length} bytes): {self.reason}{lost}'


@dataclass
class RecoveryReport:
    """What `recover` found and kept."""
    path: Path
    complete: bool            # the file was whole and verified: kept, only metadata.yaml rewritten
    messages: int             # messages in the bag now (counted from the records kept)
    chunks: int               # chunks kept (their CRC verified)
    dropped_bytes: int        # bytes after the last complete record (an unfinished chunk: lost)
    topics: dict[str, int]    # topic -> message count
    damaged: list[Damage] = field(default_factory=list)   # Damage of every record skipped
    claimed: int | None = None    # message_count metadata.yaml held before, None if unreadable
    orphaned: int = 0         # messages dropped: their channel or schema was in a damaged record

    @property
    def lost(self) -> bool:
        """True if anything of the recording was lost: a damaged record, messages without
        their channel, or an unfinished end."""
        return bool(self.damaged) or self.orphaned > 0 or self.dropped_bytes > 0


_RECORD_KINDS: dict[int, tuple[str, Any]] = {
    Opcode.HEADER: ('header', Header), Opcode.CHUNK: ('chunk', Chunk),
    Opcode.SCHEMA: ('schema', Schema), Opcode.CHANNEL: ('channel', Channel),
    Opcode.MESSAGE: ('message', Message), Opcode.METADATA: ('metadata', Metadata),
    Opcode.MESSAGE_INDEX: ('message index', MessageIndex)}
# Records of the data section that carry nothing to keep (rebuilt on rewrite).
_SKIPPED = (Opcode.ATTACHMENT, Opcode.MESSAGE_INDEX)


def recover(path: str | os.PathLike[str], storage_preset: str | None = None) -> RecoveryReport:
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
    claimed = claimed_count(directory)
    complete = _has_footer(data)

    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    metadata: list[Metadata] = []
    messages: list[Message] = []
    library = 'ftc_recorder (recovered)'
    valid_end = len(MCAP_MAGIC)
    chunks = 0
    compressed = False
    damaged: list[Damage] = []

    def take(record: object) -> None:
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

