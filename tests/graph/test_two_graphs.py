"""Two graphs at once do not see each other: each on its own ROS domain, or both on one domain
under two namespaces.

Two domains: graph A runs (lockstep, stepping as fast as it can) while graph B is held at step 0
(autostart off): B's probe must see only B's nodes, one /sim/driver_status publisher, and step 0
only, while A's probe sees A's driver hundreds of steps on. Then B runs too, and each probe keeps
seeing its own driver's steps only.
One domain, /arm1 and /arm2 (launch_graph.py --namespace): both close the loop, each on its own
clock, and no topic, service or fault crosses from one to the other.
"""
import collections

import pytest

from fara_bringup.graph import GRAPH_NODES, NODE_BY_KEY
from fara_bringup.harness import wait_until
from ftc_interfaces.msg import ActiveFaults, DriverStatus, FaultSpec
from ftc_interfaces.srv import InjectFault
from ftc_ros_common import names, qos
from rosgraph_msgs.msg import Clock

NODE_NAMES = sorted(NODE_BY_KEY[key].node_name for key in GRAPH_NODES)


def graph_nodes(graph):
    """Names of the graph's nodes as its probe sees them (the probe itself left out)."""
    return collections.Counter(name for name, _ in graph.probe.get_node_names_and_namespaces()
                               if name != 'fara_bringup_probe')


@pytest.mark.timeout(120)
def test_two_graphs_on_different_domains_do_not_see_each_other(start_graph):
    a = start_graph(clock_mode='lockstep')
    b = start_graph(clock_mode='lockstep', autostart=False)
    assert a.domain.id != b.domain.id
    a.wait_ready(timeout=60)
    b.wait_ready(timeout=60)
    for graph in (a, b):
        seen = graph_nodes(graph)
        assert sorted(seen) == NODE_NAMES and set(seen.values()) == {1}, \
            f'domain {graph.domain.id} sees {dict(seen)}'
        assert graph.probe.count_publishers('/sim/driver_status') == 1
    a.wait_for_status(lambda s: s.step >= 1000, 30, 'graph A at step 1000')
    held = b.collect(DriverStatus, '/sim/driver_status')
    k = a.status.step
    a.wait_for_status(lambda s: s.step >= k + 500, 30, '500 more steps of A')
    assert held, 'B published nothing while held (it resends step 0)'
    assert {m.step for m in held} == {0} and not any(m.started for m in held), \
        f'graph B saw steps {sorted({m.step for m in held})[:10]} while held at step 0'
    print(f'\nA (domain {a.domain.id}) at step {a.status.step}; B (domain {b.domain.id}) held: '
          f'{len(held)} statuses, all step 0')

    b.begin()
    steps_b = b.collect(DriverStatus, '/sim/driver_status')
    steps_a = a.collect(DriverStatus, '/sim/driver_status')
    k = a.status.step
    b.wait_for_status(lambda s: s.step >= 500, 30, 'graph B at step 500')
    a.wait_for_status(lambda s: s.step >= k + 500, 30, '500 more steps of A')
    for name, got in (('A', steps_a), ('B', steps_b)):
        ks = [m.step for m in list(got)]
        assert all(k2 >= k1 for k1, k2 in zip(ks, ks[1:])), \
            f'{name} saw steps going back (another driver?): {ks[:20]}'
    print(f'then both ran: A {steps_a[0].step}..{steps_a[-1].step}, '
          f'B {steps_b[0].step}..{steps_b[-1].step}, each monotonic')


@pytest.mark.timeout(180)
def test_two_graphs_in_one_domain_under_two_namespaces_do_not_cross(start_graph):
    """Two graphs on ONE domain (one reservation, shared), under /arm1 and /arm2: each closes
    its own loop on its own clock, and nothing of one reaches the other: each namespace has one
    publisher per topic, nobody publishes the global /clock, a fault injected into /arm2 reaches
    /arm2's driver only, and each driver sees one commander and no contest."""
    a = start_graph(clock_mode='lockstep', namespace='/arm1')
    b = start_graph(clock_mode='lockstep', namespace='arm2', share_domain_with=a)
    assert a.domain.id == b.domain.id and (a.namespace, b.namespace) == ('/arm1', '/arm2')
    a.wait_ready(timeout=90)
    b.wait_ready(timeout=90)
    topics = (names.CLOCK, names.JOINT_STATES, names.DRIVER_STATUS, names.JOINT_TORQUE_COMMAND,
              names.FAULT_ESTIMATE, names.ACTIVE_FAULTS)

    def nodes_in(ns):
        return sorted(n for n, node_ns in a.probe.get_node_names_and_namespaces()
                      if node_ns == ns and n != 'fara_bringup_probe')
    # Each graph's wait_ready saw its own nodes through its own probe; a's probe learns of b's
    # participants by discovery, a moment later (once, b's observer was not in a's view yet).
    wait_until(lambda: all(set(NODE_NAMES) <= set(nodes_in(g.namespace))
                           and all(a.probe.count_publishers(g.name(t)) for t in topics)
                           for g in (a, b)), 30, "a's probe to discover both graphs")
    for graph in (a, b):      # one domain: both graphs' nodes, each under its own namespace
        mine = nodes_in(graph.namespace)
        assert mine == NODE_NAMES, f'{graph.namespace}: {mine}'
        for topic in topics:
            assert a.probe.count_publishers(graph.name(topic)) == 1, graph.name(topic)
    assert a.probe.count_publishers('/clock') == 0, 'a global clock: both graphs would take it'
    assert a.probe.count_publishers('/joint_states') == 0

    # a fault for /arm2 only
    reply = b.call_service(InjectFault, b.name((names.INJECTOR, names.INJECT_FAULT)),
                           InjectFault.Request(fault=FaultSpec(
                               joint='joint_2', kind='bias', profile='constant', amplitude=5.0)))
    assert reply.success, reply.message
    latched = {graph.namespace: graph.wait_for_message(
        ActiveFaults, names.ACTIVE_FAULTS, qos_profile=qos.LATCHED) for graph in (a, b)}
    assert [f.id for f in latched['/arm2'].faults] == [reply.id] and not latched['/arm1'].faults

    statuses = {graph.namespace: graph.collect(DriverStatus, names.DRIVER_STATUS)
                for graph in (a, b)}
    clocks = {graph.namespace: graph.collect(Clock, names.CLOCK, qos.CLOCK) for graph in (a, b)}
    for graph in (a, b):
        k = graph.status.step
        graph.wait_for_status(lambda s: s.step >= k + 1000, 60,
                              f'1000 more closed-loop steps of {graph.namespace}')
    for graph in (a, b):
        ns = graph.namespace
        steps = [m.step for m in list(statuses[ns])]
        assert steps and all(k2 >= k1 for k1, k2 in zip(steps, steps[1:])), \
            f'{ns} saw steps going back (the other driver?): {steps[:20]}'
        ticks = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for m in list(clocks[ns])]
        assert ticks and all(t2 >= t1 for t1, t2 in zip(ticks, ticks[1:])), \
            f'{ns}: its clock went back (the other graph\'s?)'
        loop = graph.wait_for_diagnostic('fara_sim_driver: loop')
        values = {v.key: v.value for v in loop.values}
        assert (values['command_publishers'], values['contests']) == ('1', '0'), values
        drive = graph.wait_for_diagnostic('fara_sim_driver: drive')
        faults = {v.key: v.value for v in drive.values}['active_faults']
        assert faults == ('1' if ns == '/arm2' else '0'), (ns, faults)
    print(f'\ndomain {a.domain.id}: /arm1 at step {a.status.step}, /arm2 at step {b.status.step};'
          f' {len(statuses["/arm1"])} + {len(statuses["/arm2"])} statuses, each monotonic')
