"""The graph's interface names (ftc_ros_common.names): resolution under a namespace, the
remapping rules of a namespaced graph, and reading a recording's namespace back."""
import pytest

from ftc_ros_common import names


def test_namespace_is_fully_qualified_and_checked():
    assert names.namespace('') == names.namespace('/') == '/'
    assert names.namespace('arm1') == names.namespace('/arm1/') == '/arm1'
    assert names.namespace('/lab/arm_2') == '/lab/arm_2'
    for bad, part in (('/2arm', "'2arm'"), ('/a//b', "''"), ('/arm-1', "'arm-1'")):
        with pytest.raises(ValueError, match=f'namespace .*{part} is not a ROS name token'):
            names.namespace(bad)


def test_relative_names_and_the_remapped_globals_resolve_in_the_namespace():
    assert names.resolve(names.JOINT_STATES) == '/joint_states'
    assert names.resolve(names.DRIVER_STATUS, '/arm1') == '/arm1/sim/driver_status'
    assert names.resolve(names.CLOCK) == '/clock'
    assert names.resolve(names.CLOCK, 'arm1') == '/arm1/clock'
    assert names.resolve(names.DIAGNOSTICS, '/arm1') == '/arm1/diagnostics'
    assert names.resolve('/rosout', '/arm1') == '/rosout'        # a global that stays
    assert names.service(names.DRIVER, names.START, '/arm1') == '/arm1/fara_sim_driver/start'
    assert names.service(names.RECORDER, names.FLUSH) == '/ftc_recorder/flush'
    with pytest.raises(ValueError, match='private to a node'):
        names.resolve(names.START, '/arm1')
    with pytest.raises(ValueError, match='expected a private name'):
        names.service(names.DRIVER, 'start')


def test_remap_rules_put_a_node_and_the_two_globals_under_the_namespace():
    assert names.remap_rules('/') == []
    assert names.remap_rules('arm1') == ['__ns:=/arm1', '/clock:=clock',
                                         '/diagnostics:=diagnostics']


def test_at_root_and_from_root_are_inverse_inside_the_namespace():
    for topic in ('/joint_states', '/sim/driver_status', '/clock', '/ftc_fault_injector/x'):
        assert names.at_root(names.from_root(topic, '/arm1'), '/arm1') == topic
        assert names.at_root(topic, '/') == names.from_root(topic, '/') == topic
    assert names.at_root('/rosout', '/arm1') is None
    assert names.at_root('/arm10/joint_states', '/arm1') is None
    with pytest.raises(ValueError, match='expected a name at the root'):
        names.from_root('joint_states', '/arm1')


def test_in_namespace_keeps_the_topics_of_the_graph_in_the_namespace_only():
    domain = ['/arm1/joint_states', '/arm1/clock', '/arm1/sim/driver_status', '/arm2/joint_states',
              '/arm10/joint_states', '/arm1', '/rosout', '/parameter_events', '/joint_states']
    assert [t for t in domain if names.in_namespace(t, 'arm1/')] == \
        ['/arm1/joint_states', '/arm1/clock', '/arm1/sim/driver_status']
    assert [t for t in domain if names.in_namespace(t, '/')] == domain     # the root: all


def test_graph_namespace_of_a_recording():
    root = [names.resolve(t) for t in names.GRAPH_TOPICS] + ['/rosout', '/parameter_events']
    assert names.graph_namespace(root) == '/'
    # /sim/true_joint_states is the root's, not the joint states of a namespace /sim
    assert names.graph_namespace(['/sim/true_joint_states']) == '/'
    arm = [names.resolve(t, '/lab/arm1') for t in names.GRAPH_TOPICS] + ['/rosout']
    assert names.graph_namespace(arm) == '/lab/arm1'
    assert names.graph_namespace(['/rosout', '/other']) == '/'
    with pytest.raises(ValueError, match=r'several namespaces \(/a, /b\)'):
        names.graph_namespace(['/a/joint_states', '/b/joint_states'])
