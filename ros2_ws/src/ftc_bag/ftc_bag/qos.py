"""QoS in a bag: the offered profiles rosbag2 writes per topic, and the QoS that fits them.

A channel's metadata `offered_qos_profiles` is the YAML list of the profiles the topic's
publishers offered (metadata version 9: policies as lower-case names, durations as sec/nsec).
The recorder subscribes, and the replay publishes, with the QoS those profiles call for
(`subscription_qos`, `publisher_qos`); ftc_ros_common.qos turns the names into rclpy profiles.
"""
from collections.abc import Mapping, Sequence
from typing import Any

import yaml

from ftc_bag.layout import NS_PER_S

INFINITE_NS = 0x7FFFFFFFFFFFFFFF


def _time_dict(ns: int) -> dict[str, int]:
    sec, nsec = divmod(int(ns), NS_PER_S)
    return {'sec': sec, 'nsec': nsec}


def qos_dict(history: str, depth: int, reliability: str, durability: str,
             liveliness: str = 'automatic', deadline_ns: int = INFINITE_NS,
             lifespan_ns: int = INFINITE_NS, liveliness_lease_duration_ns: int = INFINITE_NS,
             avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 (metadata version 9) writes it; policies as lower-case
    names (keep_last, reliable, transient_local, automatic, ...), durations in ns."""
    return {
        'history': str(history).lower(),
        'depth': int(depth),
        'reliability': str(reliability).lower(),
        'durability': str(durability).lower(),
        'deadline': _time_dict(deadline_ns),
        'lifespan': _time_dict(lifespan_ns),
        'liveliness': str(liveliness).lower(),
        'liveliness_lease_duration': _time_dict(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def qos_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """The `offered_qos_profiles` channel metadata string (a YAML list, '' when empty)."""
    if not profiles:
        return ''
    return yaml.safe_dump(list(profiles), default_flow_style=False, sort_keys=False).strip()


def subscription_qos(offered: Sequence[Mapping[str, Any]]) -> tuple[str, str]:
    """(reliability, durability) for a recording subscription, from the offered profiles.

    Reliable when every publisher offers reliable (a best-effort subscription would then lose
    samples for nothing), best effort as soon as one publisher offers best effort (a reliable
    subscription would not match it); transient local when every publisher offers it (latched
    topics such as /ftc/active_faults: the recorder gets the current value on joining), else
    volatile (a transient-local subscription would not match a volatile publisher). The same
    rule as rosbag2's recorder.
    """
    if not offered:
        return 'reliable', 'volatile'
    reliable = all(p['reliability'] == 'reliable' for p in offered)
    latched = all(p['durability'] == 'transient_local' for p in offered)
    return ('reliable' if reliable else 'best_effort',
            'transient_local' if latched else 'volatile')



def offered_profiles(text: str | None) -> list[Any]:
    """The `offered_qos_profiles` metadata string -> list of profile dicts ([] when empty);
    yaml.YAMLError for text that is not YAML."""
    if not text:
        return []
    profiles = yaml.safe_load(text)
    return list(profiles) if isinstance(profiles, list) else []


def publisher_qos(offered: Sequence[Mapping[str, Any]], queue_depth: int) -> tuple[str, str, int]:
    """(reliability, durability, depth) of the replay publisher of a topic recorded with the
    `offered` profiles: `subscription_qos`'s rule; a transient-local topic keeps the recorded
    keep-last depth (1 when the bag says 0 or nothing), a volatile one `queue_depth`."""
    reliability, durability = subscription_qos(offered)
    if durability == 'transient_local':
        depths = [int(p.get('depth', 0) or 0) for p in offered
                  if str(p.get('history', '')).lower() == 'keep_last']
        return reliability, durability, max(depths + [1])
    return reliability, durability, int(queue_depth)
