"""The QoS profiles of the graph, chosen once for every node (docs/interfaces.md).

- CONTROL: the per-step loop topics (joint states, torque commands, estimates, controller state).
  Reliable, because a lost sample breaks lockstep and the recording must hold every step; keep-last
  with a queue of 1000 samples (2 s at 500 Hz), because a reliable keep-last queue overwrites a
  sample that a reader has not yet taken: the recorder takes about 28 us per message and must
  ride out bursts of a lockstep run (8 topics per step) without losing one; the depth costs no
  latency. Volatile, because a late joiner has no use for old steps.
- NEWEST: the controller's joint states. Reliable keep-last 1: a controller that falls behind in
  realtime must answer the newest state, not work through a backlog of states whose answers the
  driver would refuse as stale (in lockstep only one state is outstanding, so nothing is lost).
- LATCHED: the set of active faults. Reliable and transient local with depth 1, so a driver that
  starts or restarts after the injector still receives the current set.
- CLOCK: /clock as rclpy's time source subscribes to it (best effort, depth 1); a publisher
  offering reliable is compatible with it.
- DIAGNOSTICS: /diagnostics as the ROS diagnostics tools use it (reliable, depth 10).
- SERVICES: every service of the graph and every client of the project's tools. Reliable and
  keep-all, so that a burst of requests (or of their replies) waits in the queues instead of
  overwriting itself: with rclpy's default (keep-last 10) the injector answered 30-46 of 1,000
  concurrent InjectFault requests and carried out some whose reply was lost; with this profile
  on both sides, 1,000 of 1,000. A client with the default profile can still lose replies in its
  own queue (951 of 1,000 seen); the graph's clients (fara_bringup) use this profile.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
NEWEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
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
SERVICES = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
