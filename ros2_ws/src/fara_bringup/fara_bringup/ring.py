"""The trivial reference ring of the benchmarks: what rclpy itself allows on this machine.

Three nodes, `ring_driver` -> `ring_observer` -> `ring_controller` -> `ring_driver`, forward one
sensor_msgs/JointState per hop (topics /ring/state, /ring/estimate, /ring/command) with no
computation, in lockstep: the driver publishes step k+1 as soon as the answer to step k is back.
Each node runs under `ftc_ros_common.node_main` (EventsExecutor, gc.freeze), as the graph's nodes
do, one process per node (`python -m fara_bringup.ring --role driver|observer|controller`) or
all three in one container (`python -m fara_bringup.container --node fara_bringup.ring:RingDriver
...`). `scripts/bench/bench_graph.py` runs it beside the graph, in the same run, and gives each
lockstep figure of the graph as a ratio to the ring's (docs/performance.md).

The driver resends step 0 every RESEND_PERIOD until the ring has closed once (its peers may be
discovered in any order), then logs `ring: timing from step 0` and, after the parameter `steps`
further answers, `ring: N steps in W s` (wall time of the monotonic clock) and stops stepping.
"""
import argparse
import sys
import time

import rclpy.node
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState

from ftc_ros_common import qos, stamps
from ftc_ros_common.node_main import ConfigurationError, run

STATE, ESTIMATE, COMMAND = '/ring/state', '/ring/estimate', '/ring/command'
DT_NS = 2_000_000            # the graph's period: stamps t_k = k dt as in the graph
RESEND_PERIOD = 0.1          # s of wall time between resends of step 0
JOINTS = ('joint_1', 'joint_2', 'joint_3')
DONE_LINE = 'ring: {steps} steps in {wall:.6f} s'
DONE_PATTERN = r'ring: (\d+) steps in ([\d.]+) s'   # DONE_LINE's steps and wall time


class _Forwarder(rclpy.node.Node):
    """Takes a JointState on `source` and publishes it unchanged on `target`."""

    source = target = name = None

    def __init__(self, **node_kwargs):
        super().__init__(self.name, **node_kwargs)
        publisher = self.create_publisher(JointState, self.target, qos.CONTROL)
        self.create_subscription(JointState, self.source, publisher.publish, qos.CONTROL)


class RingObserver(_Forwarder):
    source, target, name = STATE, ESTIMATE, 'ring_observer'


class RingController(_Forwarder):
    source, target, name = ESTIMATE, COMMAND, 'ring_controller'


class RingDriver(rclpy.node.Node):
    """Publishes step k, waits for its answer on /ring/command, publishes step k+1."""

    def __init__(self, **node_kwargs):
        super().__init__('ring_driver', **node_kwargs)
        self.steps = self.declare_parameter('steps', 10000).value
        if not (isinstance(self.steps, int) and self.steps >= 1):
            raise ConfigurationError(f'steps: must be an integer >= 1, got {self.steps!r}')
        self.step = 0
        self.start_ns = None
        self.msg = JointState(name=list(JOINTS), position=[0.0] * 3, velocity=[0.0] * 3,
                              effort=[0.0] * 3)
        self.pub = self.create_publisher(JointState, STATE, qos.CONTROL)
        self.create_subscription(JointState, COMMAND, self._on_answer, qos.CONTROL)
        self.resend = self.create_timer(RESEND_PERIOD, self._publish,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _publish(self):
        self.msg.header.stamp = stamps.step_stamp(self.step, DT_NS)
        self.pub.publish(self.msg)

    def _on_answer(self, msg):
        if stamps.stamp_step(msg.header.stamp, DT_NS) != self.step or self.step > self.steps:
            return                          # an answer to a resent step 0, or after the end
        if self.start_ns is None:
            self.start_ns = time.monotonic_ns()
            self.resend.cancel()
            self.get_logger().info('ring: timing from step 0')
        self.step += 1
        if self.step > self.steps:
            wall = (time.monotonic_ns() - self.start_ns) / 1e9
            self.get_logger().info(DONE_LINE.format(steps=self.steps, wall=wall))
            return
        self._publish()


ROLES = {'driver': RingDriver, 'observer': RingObserver, 'controller': RingController}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--role', choices=ROLES, required=True)
    known, ros_args = parser.parse_known_args(argv)
    node_class = ROLES[known.role]
    run(node_class, [sys.argv[0], *ros_args], name=node_class.__name__)


if __name__ == '__main__':
    main()
