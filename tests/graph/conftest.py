"""A launch_testing-style harness for plain pytest: real node processes on a private domain.

`start_graph(**GraphConfig fields)` starts the nodes (fara_bringup.graph.Graph), each on a ROS
domain reserved for this test, with discovery kept on localhost, and returns the running Graph
(wait_ready(), wait_for_message(), call_service(), processes[key].wait_for_line()). At the end of
the test every graph is stopped; then, as launch_testing's assertExitCodes, each process must have
exited with code 0 (or the code the test declared in `graph.expected_exit_codes[key]`) and none may
be left running. The output of every process is attached to the report of a failed test.
"""
import os

import pytest

from fara_bringup.graph import Graph, GraphConfig


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    setattr(item, f'rep_{report.when}', report)


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.fixture
def start_graph(request):
    graphs = []

    def start(**config):
        config.setdefault('echo', False)
        graph = Graph(GraphConfig(**config))
        graph.expected_exit_codes = {}
        graphs.append(graph)
        return graph.start()

    yield start

    problems = []
    for graph in graphs:
        codes = graph.stop()
        for key, code in codes.items():
            expected = graph.expected_exit_codes.get(key, 0)
            if code != expected:
                problems.append(f'{key} exited with {code}, expected {expected}')
        left = [key for key, p in graph.processes.items() if _pid_alive(p.pid)]
        if left:
            problems.append(f'still running after stop: {left}')
    failed = any(getattr(request.node, f'rep_{when}', None) is not None
                 and getattr(request.node, f'rep_{when}').failed for when in ('setup', 'call'))
    if failed or problems:
        for graph in graphs:
            for key, process in graph.processes.items():
                request.node.add_report_section(
                    'teardown', f'output of {key} (pid {process.pid}, exit {process.returncode})',
                    process.output())
    if problems:
        pytest.fail('; '.join(problems))
