#!/usr/bin/env python3
"""Replay a recorded run of the graph (the `ros2 bag play` of this project; there is no rosbag2).

    .venv/bin/python scripts/replay_bag.py BAG [--rate R] [--loop] [--topics T ...]
        [--topic-regex RE] [--start-offset S] [--clock] [--clock-rate HZ] [--domain N]
        [--remap OLD:=NEW ...] [--delay S] [--wait-for-subscribers S]
        [--min-subscribers TOPIC:=N ...] [--ack-timeout S] [--ros-args ...]

Republishes the recorded CDR bytes with their original timing (log_time differences / rate, on
absolute wall-clock deadlines) and QoS (reliability, durability; transient-local topics latched),
prints progress and a summary (messages per topic), and exits 0; 2 with one line on stderr for a
missing or corrupt bag, an unknown topic or a bad option; 1 if the bag turns out damaged while
playing. Everything is done by the node `ftc_replay` (ftc_bag_tools.replay_node, whose docstring
has the details), run in this process; the flags are its parameters.

Example, the ESO rerun: observer with other gains and a recorder on domain 180, then
    replay_bag.py run1 --domain 180 --clock --topics /joint_states --wait-for-subscribers 10 \
        --min-subscribers /clock:=2
"""
import sys

from ftc_bag_tools.replay_node import main

if __name__ == '__main__':
    sys.exit(main(prog='replay_bag.py'))
