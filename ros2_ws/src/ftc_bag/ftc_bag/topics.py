"""Topic names in a bag: which topics to record (`TopicFilter`), and names made absolute.

The recorder records, and the Foxglove bridge advertises, the topics a `TopicFilter` wants;
the replay's selection of bag topics is in ftc_bag.replay_plan.
"""
import re
from dataclasses import dataclass, field


def absolute(topic: str) -> str:
    """`topic` with a leading '/' (a bag names every topic absolutely)."""
    return topic if topic.startswith('/') else '/' + topic


def is_hidden(topic: str) -> bool:
    """True when a part of the name starts with '_' (ROS's hidden topics)."""
    return any(part.startswith('_') for part in topic.split('/') if part)


@dataclass
class TopicFilter:
    """Which topics to record: an explicit list, a regex (matched in full), or everything.

    `topics` and `regex` together record the union (as `ros2 bag record --regex` with topics);
    `exclude` (a regex matched in full) removes topics; hidden topics (a name part starting with
    '_') are recorded only when listed by name or `include_hidden` is true.
    """
    topics: tuple[str, ...] = ()
    regex: str = ''
    exclude: str = ''
    include_hidden: bool = False
    _regex: re.Pattern[str] | None = field(init=False, repr=False, default=None)
    _exclude: re.Pattern[str] | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        self.topics = tuple(absolute(t) for t in self.topics if t)
        self._regex = re.compile(self.regex) if self.regex else None
        self._exclude = re.compile(self.exclude) if self.exclude else None

    @property
    def record_all(self) -> bool:
        return not self.topics and self._regex is None

    def wants(self, topic: str) -> bool:
        if self._exclude is not None and self._exclude.fullmatch(topic):
            return False
        if topic in self.topics:
            return True
        if is_hidden(topic) and not self.include_hidden:
            return False
        if self.record_all:
            return True
        return self._regex is not None and self._regex.fullmatch(topic) is not None

