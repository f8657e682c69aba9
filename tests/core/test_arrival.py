"""The log times of the recorder's batches (ftc_bag.arrival), without ROS."""
import struct

from ftc_bag.arrival import LogTimes, cdr_stamp

CLOCK, STATE, COMMAND = 1, 2, 3


def clock_msg(sec, nanosec):
    """A serialized rosgraph_msgs/Clock (little-endian CDR)."""
    return b'\x00\x01\x00\x00' + struct.pack('<iI', sec, nanosec)


def test_cdr_stamp_reads_either_byte_order_and_a_short_message_as_zero():
    assert cdr_stamp(clock_msg(3, 500)) == (3, 500)
    assert cdr_stamp(b'\x00\x00\x00\x00' + struct.pack('>iI', 3, 500)) == (3, 500)
    assert cdr_stamp(b'\x00\x01\x00\x00') == (0, 0)


def test_without_sim_time_the_log_time_is_the_arrival_in_order_of_arrival():
    times = LogTimes(sim_time=False)
    batch = [(30, STATE, b'c'), (10, STATE, b'a'), (20, COMMAND, b'b'), (20, STATE, b'b2')]
    assert times.order(batch, now_ns=999) == [(10, STATE, b'a'), (20, COMMAND, b'b'),
                                              (20, STATE, b'b2'), (30, STATE, b'c')]


def test_with_sim_time_a_message_takes_the_newest_clock_received_before_it():
    times = LogTimes(sim_time=True)
    times.clock_channel = CLOCK
    first = [(5, STATE, b's0'), (10, CLOCK, clock_msg(1, 0)), (11, STATE, b's1'),
             (12, COMMAND, b'c1'), (20, CLOCK, clock_msg(1, 50_000_000)), (21, STATE, b's2')]
    # before the first /clock of the recording: the node's clock at the take
    assert [t for t, _, _ in times.order(first, now_ns=7)] == \
        [7, 1_000_000_000, 1_000_000_000, 1_000_000_000, 1_050_000_000, 1_050_000_000]
    # the next batch goes on from the newest /clock, not from the node's clock at its take
    assert times.order([(30, STATE, b's3')], now_ns=2_000_000_000) == \
        [(1_050_000_000, STATE, b's3')]


def test_with_sim_time_and_no_recorded_clock_the_take_time_is_used():
    times = LogTimes(sim_time=True)
    assert times.order([(2, STATE, b'b'), (1, COMMAND, b'a')], now_ns=42) == \
        [(42, COMMAND, b'a'), (42, STATE, b'b')]
