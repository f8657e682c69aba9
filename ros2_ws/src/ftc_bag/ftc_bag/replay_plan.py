"""The replay's plan (`ros2 bag play` for this graph's bags): what to publish, on which topic, when.

The replay node (ftc_bag_tools.replay_node, whose docstring says what is replayed and how)
creates the publishers and publishes what `ReplayPlan.events()` yields at the wall time
`wall_offset` gives; every rule of selection, remapping, timing, looping, start offset and the
generated /clock is here, without rclpy.
"""
import math
import os
import re
from collections.abc import Collection, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

from ftc_bag.layout import NS_PER_S, BagError
from ftc_bag.qos import publisher_qos
from ftc_bag.reading import Bag
from ftc_bag.topics import absolute

CLOCK_TOPIC = '/clock'
CLOCK = None   # the topic of a /clock event in ReplayPlan.events()


class ReplayError(BagError):
    """A selection or an option that does not fit the bag; one-line message naming it."""



def select_topics(bag_topics: Collection[str], topics: Iterable[str] = (),
                  regex: str = '') -> list[str]:
    """Bag topics to replay: the union of `topics` and those `regex` matches in full; all when
    both are empty. ReplayError for a listed topic the bag lacks or a regex that selects none."""
    names = [absolute(t) for t in topics if t]
    unknown = [t for t in names if t not in bag_topics]
    if unknown:
        raise ReplayError(f'topics: {", ".join(unknown)} not in the bag (it has '
                          f'{", ".join(sorted(bag_topics))})')
    if not names and not regex:
        return sorted(bag_topics)
    selected = set(names)
    if regex:
        try:
            pattern = re.compile(regex)
        except re.error as err:
            raise ReplayError(f'topic_regex: invalid regex {regex!r}: {err}') from None
        matched = {t for t in bag_topics if pattern.fullmatch(t)}
        if not matched and not names:
            raise ReplayError(f'topic_regex: {regex!r} matches no topic of the bag (it has '
                              f'{", ".join(sorted(bag_topics))})')
        selected |= matched
    return sorted(selected)


def parse_remaps(items: Iterable[str], bag_topics: Collection[str]) -> dict[str, str]:
    """['OLD:=NEW', ...] -> {OLD: NEW}; ReplayError for a malformed rule or an OLD not in the
    bag."""
    remap: dict[str, str] = {}
    for item in items:
        old, sep, new = item.partition(':=')
        old, new = old.strip(), new.strip()
        if not sep or not old or not new:
            raise ReplayError(f'remap: {item!r} is not OLD:=NEW')
        old, new = absolute(old), absolute(new)
        if old not in bag_topics:
            raise ReplayError(f'remap: {old} not in the bag (it has '
                              f'{", ".join(sorted(bag_topics))})')
        remap[old] = new
    return remap


def parse_counts(items: Iterable[str], topics: Collection[str]) -> dict[str, int]:
    """['TOPIC:=N', ...] -> {TOPIC: N} for the output topics `topics`; ReplayError if not."""
    counts: dict[str, int] = {}
    for item in items:
        topic, sep, number = item.partition(':=')
        topic = absolute(topic.strip())
        if not sep or not number.strip().isdigit():
            raise ReplayError(f'min_subscribers: {item!r} is not TOPIC:=N (N >= 0)')
        if topic not in topics:
            raise ReplayError(f'min_subscribers: {topic} is not a replayed topic '
                              f'({", ".join(topics)})')
        counts[topic] = int(number)
    return counts


@dataclass
class ReplayPlan:
    """What to publish and when: `events()` yields (pass, bag time ns, topic or CLOCK, bytes or
    None) in publishing order; `wall_offset(pass, t)` is the second after the start of playback
    at which to publish it."""

    bag: Bag
    topics: list[str]               # bag topics replayed (after dropping a recorded /clock)
    remap: dict[str, str] = field(default_factory=dict)
    rate: float = 1.0
    loop: bool = False
    start_offset: float = 0.0       # s of bag time
    clock: bool = False
    clock_rate: float = 100.0       # Hz of bag time, in gaps between messages
    # selected topics not replayed, with why
    dropped: list[tuple[str, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ReplayError(f'rate: must be a finite speed factor > 0, got {self.rate}')
        if not (math.isfinite(self.start_offset) and self.start_offset >= 0):
            raise ReplayError(f'start_offset: must be >= 0 s, got {self.start_offset}')
        if self.start_offset * NS_PER_S > self.bag.duration_ns:
            raise ReplayError(f'start_offset: {self.start_offset} s is past the end of the bag '
                              f'({self.bag.duration_ns / NS_PER_S:.3f} s long)')
        if self.clock and not (math.isfinite(self.clock_rate) and self.clock_rate > 0):
            raise ReplayError(f'clock_rate: must be > 0 Hz, got {self.clock_rate}')
        if self.clock:
            for topic in list(self.topics):
                if self.output(topic) == CLOCK_TOPIC:
                    self.topics.remove(topic)
                    self.dropped.append((topic, 'recorded /clock not replayed: the clock option '
                                                'publishes /clock from the bag time'))
        if not self.topics and not self.clock:
            raise ReplayError('nothing to replay (every selected topic was dropped)')
        self.origin_ns = self.bag.start_ns + round(self.start_offset * NS_PER_S)
        # A pass lasts until the bag's end; at least 1 ms so that a loop over a bag whose
        # messages share one time does not spin.
        self.pass_ns = max(self.bag.end_ns - self.origin_ns, 1_000_000)
        self._clock_period_ns = max(1, round(NS_PER_S / self.clock_rate)) if self.clock else 0

    def output(self, topic: str) -> str:
        """The topic name a bag topic is published on."""
        return self.remap.get(topic, topic)

    def latched(self) -> list[str]:
        return [t for t in self.topics
                if publisher_qos(self.bag.topics[t].offered_qos_profiles, 1)[1]
                == 'transient_local']

    def wall_offset(self, pass_index: int, t_ns: int) -> float:
        return (pass_index * self.pass_ns + (t_ns - self.origin_ns)) / self.rate / NS_PER_S

    def events(self) -> Iterator[tuple[int, int, str | None, bytes | None]]:
        pass_index = 0
        while True:
            yield from self._pass(pass_index)
            pass_index += 1
            if not self.loop:
                return

    def _pass(self, i: int) -> Iterator[tuple[int, int, str | None, bytes | None]]:
        origin, period = self.origin_ns, self._clock_period_ns
        last_clock = None
        if self.clock:
            yield i, origin, CLOCK, None
            last_clock, next_tick = origin, origin + period
        if self.start_offset > 0:
            seeds = self.bag.latest_before(self.latched(), origin)
            for topic, (_log_time, data) in sorted(seeds.items(), key=lambda kv: kv[1][0]):
                yield i, origin, topic, data
        for t, topic, data in self.bag.messages(self.topics, origin, None):
            if self.clock and t != last_clock:
                while next_tick < t:
                    yield i, next_tick, CLOCK, None
                    next_tick += period
                yield i, t, CLOCK, None
                last_clock, next_tick = t, t + period
            yield i, t, topic, data
        if self.clock:
            while next_tick <= self.bag.end_ns:
                yield i, next_tick, CLOCK, None
                next_tick += period


def open_plan(bag: Bag | str | os.PathLike[str], topics: Iterable[str] = (),
              topic_regex: str = '', remap: Iterable[str] = (), **options: Any) -> ReplayPlan:
    """Bag + selection + options -> ReplayPlan (ReplayError naming the option on a bad one)."""
    bag = bag if isinstance(bag, Bag) else Bag(bag)
    selected = select_topics(bag.topics, topics, topic_regex)
    remaps = parse_remaps(remap, bag.topics)
    for topic in selected:
        fmt = bag.topics[topic].serialization_format
        if fmt != 'cdr':
            raise ReplayError(f'{topic}: serialization format {fmt!r} is not cdr')
    return ReplayPlan(bag, selected, remaps, **options)
