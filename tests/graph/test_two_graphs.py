"""Two graphs at once, each on its own ROS domain, do not see each other.

Graph A runs (lockstep, stepping as fast as it can) while graph B is held at step 0 (autostart
off): B's probe must see only B's nodes, one /sim/driver_status publisher, and step 0 only, while
A's probe sees A's driver hundreds of steps on. Then B runs too, and each probe keeps seeing its
own driver's steps only.
"""
import collections

import pytest

from fara_bringup.graph import GRAPH_NODES, NODE_BY_KEY
from ftc_interfaces.msg import DriverStatus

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
