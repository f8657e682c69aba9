"""The composed graph (fara_bringup.container: every node in one process under one executor) and
what its container refuses. That it reproduces the offline simulator as the separate processes
do is tested in test_lockstep_matches_simulator.py."""
import subprocess
import sys

import pytest

from fara_bringup.graph import COMPOSED_KEY, Graph, GraphConfig


def container(*args, timeout=60):
    return subprocess.run([sys.executable, '-m', 'fara_bringup.container', *args],
                          capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


@pytest.mark.parametrize('args, needle', [
    ((), 'every --node needs a MODULE:CLASS'),
    (('--ros-args',), "'--ros-args' before the first --node"),
    (('--node', 'ftc_observer.observer_node'), 'is not MODULE:CLASS'),
    (('--node', 'ftc_observer.observer_node:NoSuchNode'), 'cannot load node class'),
], ids=['nothing', 'arguments first', 'no class', 'unknown class'])
def test_the_container_refuses_bad_arguments_with_exit_code_2(args, needle):
    done = container(*args)
    assert done.returncode == 2, done.stderr
    assert needle in done.stderr and 'Traceback' not in done.stderr


@pytest.mark.timeout(90)
def test_a_composed_node_refusing_its_parameters_ends_the_container_naming_it(start_graph):
    graph = start_graph(nodes=('injector', 'driver'), composed=True,
                        params={'driver': {'status_period': -1.0}})
    graph.expected_exit_codes[COMPOSED_KEY] = 2
    process = graph.processes[COMPOSED_KEY]
    assert process.popen.wait(60) == 2, process.output()
    # exit code 2 and one line naming the node: the documented output of a refused parameter
    errors = [line for line in process.lines if 'configuration error' in line]
    assert errors == ['fara_sim_driver.driver_node:DriverNode: configuration error: '
                      'status_period: must be finite and >= 0 s, got -1.0'], process.output()


def test_a_prefix_must_name_a_process_of_the_graph():
    with pytest.raises(ValueError, match='not a process of this graph'):
        Graph(GraphConfig(composed=True, prefix={'driver': ['chrt', '-f', '50']}))
    with pytest.raises(ValueError, match='not a process of this graph'):
        Graph(GraphConfig(nodes=('driver',), prefix={'controller': ['nice']}))
