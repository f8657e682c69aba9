"""Reading a bag: its messages as raw CDR by topic (rosbags), or in log-time order (mcap).

- `read_raw(path, topics)`: every message of the wanted topics of any rosbag2 bag (ours or
  `ros2 bag record`'s), raw, with the typestore of the bag's own schemas (else ROS 2 Jazzy plus
  the installed ftc_interfaces), the connections, the message counts and the run record. The
  analysis reads a bag through it (ftc_bag_tools.bag_reader), its columns through
  ftc_bag.decoding.
- `Bag(path)`: an MCAP bag's summary (topics with their QoS and counts, start and end) and
  `messages(topics, start, end)` in log-time order with CRCs validated. The replay plays through
  it (ftc_bag.replay_plan).
- `describe_read_error(err)`: what the exception a reader raised means for the file, in words.

Every failure is a `BagError` of one line naming the path.
"""
import os
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ftc_bag.layout import MCAP_MAGIC, RECOVER_HINT, BagError, first_line
from ftc_bag.metadata import read_run_record
from ftc_bag.qos import offered_profiles
from ftc_bag.type_registry import typestore


def describe_read_error(err: BaseException) -> str:
    """What is wrong with an MCAP file, in words, from the exception its reader raised (rosbags'
    and mcap's messages name a Python detail: `ord() expected a character`, a bare `'nsec'`, an
    EndOfFile). Used by read_raw, Bag and the replay's playback."""
    text = first_line(err)
    name = type(err).__name__
    if name in ('EndOfFile', 'EOFError') or 'ord() expected' in text \
            or text.startswith('Truncated record') or 'summary offset' in text:
        return f'the file ends inside a record: it is truncated or its index is damaged; ' \
               f'{RECOVER_HINT}'
    if name == 'RecordLengthLimitExceeded' or 'exceeds limit' in text:
        return 'a record claims an impossible length: the file is damaged'
    if 'checksum' in text.lower() or 'crc' in text.lower():
        return f'a chunk fails its CRC checksum: the file is damaged ({text})'
    if isinstance(err, KeyError):
        return (f'the summary names a field {text} that is missing (the channel or schema '
                'records are damaged)')
    if 'hash mismatch' in text or 'Could not parse' in text:
        return ('a message definition (schema) in the file is unreadable or does not match '
                'its type: the file is damaged')
    if name in ('UnicodeDecodeError', 'ScannerError', 'ParserError') or 'YAML' in text:
        return 'text in the file (a name or the QoS metadata) is garbled: the file is damaged'
    return f'{text}; {RECOVER_HINT}'


def read_raw(path: str | os.PathLike[str], topics: Collection[str],
             rename: Callable[[list[str]], Mapping[str, str | None]] | None = None,
             ) -> tuple[Path, Any, dict[str, Any], dict[str, list[bytes]], dict[str, Any],
                        dict[str, int]]:
    """(bag directory, typestore, connections by topic, {topic: [raw CDR, ...]} of the wanted
    `topics` in file order, decoded ftc_run record, {topic: message count}) of the bag at `path`
    (its directory or .mcap file); BagError for a path that is not a readable bag.

    `rename(bag_topics)` maps each topic name of the bag to the name it is read under, None to
    skip it (a graph's topics under a namespace read as the root's: ftc_bag_tools.bag_reader);
    a ValueError it raises is the bag's BagError. Without it, topics keep their names."""
    from rosbags.highlevel import AnyReader
    path = Path(path)
    if path.suffix == '.mcap' and path.is_file():
        path = path.parent
    if not path.exists():
        raise BagError(f'{path}: no such bag')
    if not path.is_dir():
        raise BagError(f'{path}: not a rosbag2 bag (expected a directory with metadata.yaml)')
    if not (path / 'metadata.yaml').is_file():
        hint = (' (an MCAP file without it: a recorder killed before it wrote it? run '
                'ftc_bag_recover on the bag)') if list(path.glob('*.mcap')) else ''
        raise BagError(f'{path}: not a rosbag2 bag (no metadata.yaml){hint}')
    files = ', '.join(str(f) for f in sorted(path.glob('*.mcap'))) or str(path)
    try:
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    except Exception as err:  # rosbags raises many kinds for broken files  # noqa: BLE001
        raise BagError(f'{files}: cannot read the bag: {describe_read_error(err)}') from None
    try:
        in_bag = [con.topic for con in reader.connections]
        try:
            read_as = rename(in_bag) if rename else {t: t for t in in_bag}
        except ValueError as err:
            raise BagError(f'{files}: {err}') from None
        connections: dict[str, Any] = {}
        for con in reader.connections:
            name = read_as.get(con.topic)
            if name is not None:
                connections.setdefault(name, con)
        wanted = [c for t, c in connections.items() if t in topics]
        raws: dict[str, list[bytes]] = {t: [] for t in topics if t in connections}
        name_of = {c.id: t for t, c in connections.items()}
        for con, _timestamp, raw in reader.messages(connections=wanted):
            raws[name_of[con.id]].append(raw)
        run_meta = read_run_record(path)
        store = reader.typestore
    except BagError:
        raise
    except Exception as err:  # noqa: BLE001
        raise BagError(f'{files}: cannot read the bag: {describe_read_error(err)}') from None
    finally:
        reader.close()
    counts = {t: c.msgcount for t, c in connections.items()}
    return path, store, connections, raws, run_meta, counts


@dataclass
class BagTopic:
    """A topic of a bag opened for playing."""
    name: str
    type: str                       # pkg/msg/Type
    serialization_format: str
    # dicts as in metadata.yaml (reliability, durability, ...)
    offered_qos_profiles: list[dict[str, Any]]
    message_count: int = 0


class Bag:
    """A rosbag2 MCAP bag opened for reading: `topics` {name: BagTopic}, `start_ns`, `end_ns`,
    and `messages(topics, start_ns, end_ns)` in log-time order. Raises BagError (one line)
    for a missing, unreadable or incomplete bag."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        from mcap.exceptions import McapError
        from mcap.reader import make_reader
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f'{self.path}: no such bag (a rosbag2 directory or .mcap file)')
        self.files = self._files()
        self.topics: dict[str, BagTopic] = {}
        starts: list[int] = []
        ends: list[int] = []
        for file in self.files:
            try:
                with open(file, 'rb') as stream:
                    if stream.read(8) != MCAP_MAGIC:
                        raise BagError(f'{file}: not an MCAP file (bad magic)')
                    stream.seek(0)
                    summary = make_reader(stream).get_summary()
            except BagError:
                raise
            except OSError as err:
                raise BagError(f'{file}: cannot read: {err.strerror}') from None
            except (McapError, ValueError, EOFError, KeyError, IndexError) as err:
                raise BagError(f'{file}: corrupt MCAP file: '
                               f'{describe_read_error(err)}') from None
            if summary is None or summary.statistics is None:
                raise BagError(f'{file}: incomplete MCAP file (no summary: a recorder that '
                               'was killed?); run ftc_bag_recover on the bag first')
            counts = summary.statistics.channel_message_counts
            for channel in summary.channels.values():
                schema = summary.schemas.get(channel.schema_id)
                topic = self.topics.get(channel.topic)
                if topic is None:
                    try:
                        profiles = offered_profiles(
                            channel.metadata.get('offered_qos_profiles', ''))
                    except yaml.YAMLError as err:
                        raise BagError(f'{file}: corrupt MCAP file: {channel.topic}: '
                                       f'{describe_read_error(err)}') from None
                    topic = self.topics[channel.topic] = BagTopic(
                        channel.topic, schema.name if schema else '', channel.message_encoding,
                        profiles)
                topic.message_count += counts.get(channel.id, 0)
            if summary.statistics.message_count:
                starts.append(summary.statistics.message_start_time)
                ends.append(summary.statistics.message_end_time)
        if not starts:
            raise BagError(f'{self.path}: the bag holds no message')
        self.start_ns, self.end_ns = min(starts), max(ends)
        self.message_count = sum(t.message_count for t in self.topics.values())

    def _files(self) -> list[Path]:
        if self.path.is_file():
            return [self.path]
        meta = self.path / 'metadata.yaml'
        if not meta.is_file():
            found = sorted(self.path.glob('*.mcap'))
            if len(found) == 1:      # metadata.yaml lost: the one MCAP file is the bag
                return found
            raise BagError(f'{self.path}: not a bag (no metadata.yaml, '
                           f'{len(found)} .mcap files)')
        try:
            info = yaml.safe_load(meta.read_text(encoding='utf-8'))['rosbag2_bagfile_information']
            storage = info.get('storage_identifier', 'mcap')
            relative = list(info['relative_file_paths'])
        except (yaml.YAMLError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as err:
            raise BagError(f'{meta}: corrupt metadata.yaml ({type(err).__name__}: '
                           f'{first_line(err)})') from None
        if storage != 'mcap':
            raise BagError(f'{meta}: storage {storage!r} is not supported (only mcap)')
        files = [self.path / name for name in relative]
        missing = [str(f) for f in files if not f.is_file()]
        if missing or not files:
            raise BagError(f'{self.path}: bag file(s) missing: {", ".join(missing) or "none"}')
        return files

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns

    def messages(self, topics: Iterable[str], start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[tuple[int, str, bytes]]:
        """(log_time ns, topic, CDR bytes) of `topics` with start_ns <= log_time < end_ns, in
        log-time order (ties in file order), file after file. McapError etc. propagate."""
        from mcap.reader import make_reader
        for file in self.files:
            with open(file, 'rb') as stream:
                reader = make_reader(stream, validate_crcs=True)
                for _schema, channel, message in reader.iter_messages(
                        topics=list(topics), starting_at=start_ns, ending_before=end_ns):
                    yield message.log_time, channel.topic, message.data

    def latest_before(self, topics: Collection[str], t_ns: int) -> dict[str, tuple[int, bytes]]:
        """{topic: (log_time, bytes)} of the last message of each topic logged before t_ns."""
        latest: dict[str, tuple[int, bytes]] = {}
        if topics:
            for log_time, topic, data in self.messages(topics, None, t_ns):
                latest[topic] = (log_time, data)
        return latest
