"""The log times of messages taken in batches (the recorder, ftc_recorder.recorder_node).

A batch is what waited on the recording subscriptions at one take: (received_timestamp in ns of
the system clock, channel id, serialized message) per message. `LogTimes.order` puts a batch in
the order the middleware received it, across topics (a stable sort: a topic's own order is kept
on a tie), and gives each message the log_time rosbag2 would have written, the node's clock at
its arrival:

- without use_sim_time, its received_timestamp (ROS time is the system clock);
- with use_sim_time, graph time: the time of the newest /clock message received before it,
  taken from the recorded /clock in that order (what the node's clock said when the message
  arrived); before the first recorded /clock, and when /clock is not recorded, the node's clock
  at the take (`now_ns`).
"""
import struct
from collections.abc import Iterable
from operator import itemgetter

NS_PER_S = 1_000_000_000


def cdr_stamp(data: bytes) -> tuple[int, int]:
    """(sec, nanosec) of the first two 32-bit fields of a CDR (XCDR1/2, plain) message: the stamp
    of a stamped type (a std_msgs/Header or builtin_interfaces/Time first). After the 4-byte
    encapsulation header, whose second byte is odd for little endian; both fields are 4-byte
    aligned at offset 0 of the body. (0, 0) for a message too short to hold one."""
    if len(data) < 12:
        return 0, 0
    sec, nanosec = struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)
    return sec, nanosec


class LogTimes:
    """The log times of the batches of one recording; see the module docstring."""

    def __init__(self, sim_time: bool):
        self.sim_time = sim_time
        self.clock_channel: int | None = None   # channel id of the recorded /clock, once added
        self._graph_ns: int | None = None       # graph time of the newest recorded /clock

    def order(self, batch: Iterable[tuple[int, int, bytes]],
              now_ns: int) -> list[tuple[int, int, bytes]]:
        """(log_time ns, channel id, data) of every message of `batch`, in order of arrival."""
        arrived = sorted(batch, key=itemgetter(0))
        if not self.sim_time:
            return arrived
        clock = self.clock_channel
        graph = now_ns if clock is None or self._graph_ns is None else self._graph_ns
        out = []
        for _received, channel, data in arrived:
            if channel == clock:
                sec, nanosec = cdr_stamp(data)
                graph = sec * NS_PER_S + nanosec
            out.append((graph, channel, data))
        if clock is not None:
            self._graph_ns = graph
        return out
