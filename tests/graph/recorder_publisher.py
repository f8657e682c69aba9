#!/usr/bin/env python3
"""Throwaway publisher for the recorder tests (tests/graph/test_recorder.py); not a graph node.

    python recorder_publisher.py --count N [--prefix /test] [--burst-count M] [--wait-topics]

1. Publishes one latched ftc_interfaces/ActiveFaults on <prefix>/active_faults (LATCHED QoS)
   before anything else, so that the recorder only gets it through transient local durability.
2. Waits until every other publisher is matched by a subscriber (the recorder), then 0.5 s.
3. 500 Hz phase (absolute deadlines on the monotonic clock): for k = 0..N-1, /clock = t_k, then
   sensor_msgs/JointState on <prefix>/joint_states_500hz stamped t_k with position[0] = k, and
   ftc_interfaces/FaultEstimate on <prefix>/fault_estimate with step = k (CONTROL QoS). Stamps:
   t_k = (start_step + k) * 2 ms.
4. Full-speed phase: M JointState on <prefix>/joint_states_burst (CONTROL QoS) in a tight loop,
   position[0] = k.
5. Waits for every sample to be acknowledged (reliable), prints one JSON line with what it
   published and when (wall times, rates), exits 0.
"""
import argparse
import json
import sys
import time

import rclpy
from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ftc_interfaces.msg import ActiveFaults, FaultEstimate, FaultSpec
from ftc_ros_common import qos

DT_NS = 2_000_000
JOINTS = ['joint_1', 'joint_2', 'joint_3']


def stamp(step):
    sec, nanosec = divmod(step * DT_NS, 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def joint_state(k, step):
    msg = JointState(name=JOINTS, position=[float(k), 0.5, -0.25], velocity=[0.1, 0.2, 0.3],
                     effort=[1.0, -2.0, float(k) * 1e-3])
    msg.header.stamp = stamp(step)
    return msg


def fault_estimate(k, step):
    msg = FaultEstimate(step=step, joint_names=JOINTS, phi_hat=[float(k), 0.0, 1.0],
                        phi_hat_filtered=[0.5, 0.25, 0.125], torque_estimate=[1.0, 2.0, 3.0],
                        threshold_lower=[-1.0] * 3, threshold_upper=[1.0] * 3,
                        detected=[False, True, False], detection_time=[float('nan'), 1.5,
                                                                      float('nan')],
                        isolated_joint=1)
    msg.header.stamp = stamp(step)
    return msg


def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument('--count', type=int, default=1000, help='messages of the 500 Hz phase')
    parser.add_argument('--burst-count', type=int, default=None,
                        help='messages of the full-speed phase (default: --count)')
    parser.add_argument('--prefix', default='/test')
    parser.add_argument('--start-step', type=int, default=1000)
    parser.add_argument('--match-timeout', type=float, default=30.0)
    parser.add_argument('--burst-rate', type=float, default=0.0,
                        help='messages/s of the burst phase; 0 = full speed (default)')
    parser.add_argument('--burst-depth', type=int, default=None,
                        help='keep-last depth of the full-speed publisher (default: CONTROL, 50)')
    args = parser.parse_args(argv)
    burst = args.count if args.burst_count is None else args.burst_count

    rclpy.init()
    node = rclpy.create_node('recorder_test_publisher')
    latched = node.create_publisher(ActiveFaults, f'{args.prefix}/active_faults', qos.LATCHED)
    fault = FaultSpec(id=7, joint='joint_2', kind='bias', profile='step', amplitude=3.5,
                      start=1.0)
    latched_msg = ActiveFaults(faults=[fault])
    latched_msg.header.stamp = stamp(args.start_step)
    latched.publish(latched_msg)

    clock = node.create_publisher(Clock, '/clock', qos.CLOCK)
    states = node.create_publisher(JointState, f'{args.prefix}/joint_states_500hz', qos.CONTROL)
    estimates = node.create_publisher(FaultEstimate, f'{args.prefix}/fault_estimate',
                                      qos.CONTROL)
    burst_qos = qos.CONTROL
    if args.burst_depth is not None:
        burst_qos = QoSProfile(history=qos.CONTROL.history, depth=args.burst_depth,
                               reliability=qos.CONTROL.reliability,
                               durability=qos.CONTROL.durability)
    bursts = node.create_publisher(JointState, f'{args.prefix}/joint_states_burst', burst_qos)
    pubs = (clock, states, estimates, bursts)

    deadline = time.monotonic() + args.match_timeout
    while any(p.get_subscription_count() == 0 for p in pubs):
        if time.monotonic() > deadline:
            missing = [p.topic_name for p in pubs if p.get_subscription_count() == 0]
            print(f'recorder_publisher: no subscriber on {missing}', file=sys.stderr)
            return 1
        time.sleep(0.05)
    time.sleep(0.5)
    print('matched', flush=True)

    # 500 Hz phase, absolute deadlines.
    clock.publish(Clock(clock=stamp(args.start_step)))
    time.sleep(0.1)
    start_wall = time.time()
    t0 = time.monotonic()
    for k in range(args.count):
        step = args.start_step + k
        target = t0 + k * DT_NS * 1e-9
        delay = target - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        clock.publish(Clock(clock=stamp(step)))
        states.publish(joint_state(k, step))
        estimates.publish(fault_estimate(k, step))
    rate_elapsed = time.monotonic() - t0

    # Full-speed phase.
    last_step = args.start_step + args.count
    msgs = [joint_state(k, last_step) for k in range(burst)]
    t1 = time.monotonic()
    if args.burst_rate > 0:
        period = 1.0 / args.burst_rate
        for k, msg in enumerate(msgs):
            delay = t1 + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            bursts.publish(msg)
    else:
        for msg in msgs:
            bursts.publish(msg)
    burst_elapsed = time.monotonic() - t1
    acked = all(p.wait_for_all_acked(Duration(seconds=10.0)) for p in pubs)
    print(json.dumps({
        'count': args.count, 'burst_count': burst, 'prefix': args.prefix,
        'start_step': args.start_step, 'start_wall': start_wall,
        'rate_elapsed': rate_elapsed, 'burst_elapsed': burst_elapsed,
        'burst_rate': burst / burst_elapsed if burst_elapsed > 0 else 0.0, 'acked': acked,
    }), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
