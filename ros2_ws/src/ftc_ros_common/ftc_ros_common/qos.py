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

Recording, replaying and bridging a topic: `endpoint_qos` turns a publisher's QoS into the
profile dict a bag stores (ftc_bag.qos), `profile` turns the policy names of ftc_bag.qos's rules
back into a QoSProfile, and `matching_profile` is the subscription that receives from every
publisher of a topic (the recorder's and the Foxglove bridge's).
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ftc_bag.qos import qos_dict, subscription_qos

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


_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {'transient_local': DurabilityPolicy.TRANSIENT_LOCAL,
               'volatile': DurabilityPolicy.VOLATILE}


def endpoint_qos(profile):
    """rclpy QoSProfile of a publisher -> the dict rosbag2 writes in offered_qos_profiles."""
    return qos_dict(profile.history.name, profile.depth, profile.reliability.name,
                    profile.durability.name, profile.liveliness.name,
                    profile.deadline.nanoseconds, profile.lifespan.nanoseconds,
                    profile.liveliness_lease_duration.nanoseconds,
                    profile.avoid_ros_namespace_conventions)


def profile(reliability, durability, depth):
    """Keep-last `depth` QoSProfile of the policy names 'reliable' / 'best_effort' and
    'transient_local' / 'volatile' (ftc_bag.qos)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=_RELIABILITY[reliability], durability=_DURABILITY[durability])


def matching_profile(offered, depth):
    """The QoSProfile of a subscription that receives from every publisher whose offered QoS
    (endpoint_qos dicts) are `offered` (ftc_bag.qos.subscription_qos), keep-last `depth`. The
    recorder's, and the Foxglove bridge's."""
    return profile(*subscription_qos(offered), depth)
