"""The QoS profiles of the graph, chosen once for every node (docs/interfaces.md).

- CONTROL: the per-step loop topics (joint states, torque commands, estimates, controller state).
  Reliable, because a lost sample breaks lockstep and the recording must hold every step; keep-last
  with a queue of 50 steps (100 ms at 500 Hz), because a reliable depth-1 queue still overwrites a
  sample when a reader falls one step behind; volatile, because a late joiner has no use for old
  steps.
- LATCHED: the set of active faults. Reliable and transient local with depth 1, so a driver that
  starts or restarts after the injector still receives the current set.
- CLOCK: /clock as rclpy's time source subscribes to it (best effort, depth 1); a publisher
  offering reliable is compatible with it.
- DIAGNOSTICS: /diagnostics as the ROS diagnostics tools use it (reliable, depth 10).
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)
DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
