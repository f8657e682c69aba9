"""A launch_testing-style harness for plain pytest: real node processes on a private domain.

`start_graph(**GraphConfig fields)` starts the nodes (fara_bringup.harness.HarnessGraph), each
on a ROS domain reserved for this test (an id of TEST_DOMAINS, held by flock as
fara_bringup.domain does), with discovery kept on localhost, and returns the running graph
(wait_ready(), wait_for_message(), call_service(), processes[key].wait_for_line()).
`start_graph(namespace='/b', share_domain_with=a)` starts a graph on the domain of graph `a`
(its reservation shared, DomainReservation.share()), under another namespace. At the end of the test every
graph is stopped; then, as launch_testing's assertExitCodes, each process must have exited with
code 0 (or the code the test declared in `graph.expected_exit_codes[key]`) and none may be left
running. The output of every process is attached to the report of a failed test.

- `start_graph.stop(graph)` stops one graph at once (to free the CPU for the next one) and fails
  the test if an exit code is not the expected one;
- `start_module_graph` is the same for a module: graphs shared by the tests of one module (or
  module-level results computed once), stopped and checked after the module's last test; the
  outputs are attached to the report of every failed test that used it;
- `free_domain()` gives an id of TEST_DOMAINS that no graph holds now, for a process that reserves
  its domain itself (scripts/launch_graph.py --domain).

A graph of which a process was killed (SIGKILL, negative exit code) leaves Fast DDS shared-memory
segments in /dev/shm; after such a graph stops, `clean_dead_shm_segments` removes the segments
whose owner is gone, as `fastdds shm clean` does (the owner holds an flock on `<segment>_el`).
"""
import fcntl
import glob
import os
import random
import time

import pytest

from fara_bringup.domain import reserve_domain
from fara_bringup.graph import GraphConfig
from fara_bringup.harness import HarnessGraph

# The test process's own probe nodes discover on this machine only, as the children do.
os.environ.pop('ROS_LOCALHOST_ONLY', None)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

TEST_DOMAINS = range(150, 231)   # ROS_DOMAIN_IDs of the graphs of these tests
STOP_GRACE = 10.0                 # s from SIGINT to SIGKILL at teardown: a node's DDS teardown
                                  # can stall for seconds on a loaded machine


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def clean_dead_shm_segments(min_age=5.0):
    """Remove Fast DDS segments /dev/shm/fastrtps_<id> whose owner process has ended (its lock
    file `<id>_el` is not locked), older than `min_age` s; port segments are left alone.
    Returns the number removed."""
    removed = 0
    for lock in glob.glob('/dev/shm/fastrtps_*_el'):
        segment = lock[:-len('_el')]
        if os.path.basename(segment).startswith('fastrtps_port'):
            continue
        try:
            if time.time() - os.stat(lock).st_mtime < min_age:
                continue
            fd = os.open(lock, os.O_RDONLY)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue                 # held: the owner is alive
        else:
            for path in (segment, lock):
                try:
                    os.unlink(path)
                except FileNotFoundError:
                    pass
            removed += 1
        finally:
            os.close(fd)
    return removed


class GraphStarter:
    """Starts graphs on free domains of TEST_DOMAINS and checks how their processes ended."""

    def __init__(self):
        self.graphs = []
        self.stopped = {}      # id(graph) -> exit codes

    def __call__(self, share_domain_with=None, **config):
        config.setdefault('echo', False)
        if share_domain_with is not None:
            return self._start(HarnessGraph(GraphConfig(**config),
                                            domain=share_domain_with.domain.share()))
        if config.get('domain_id') is not None:
            return self._start(HarnessGraph(GraphConfig(**config)))
        candidates = list(TEST_DOMAINS)
        random.shuffle(candidates)
        for domain in candidates:
            graph = HarnessGraph(GraphConfig(**dict(config, domain_id=domain)))
            try:
                return self._start(graph)
            except RuntimeError:
                if graph.domain is not None:   # reserved: the failure is not the domain's
                    raise
        raise RuntimeError(f'no free ROS domain in {TEST_DOMAINS.start}..{TEST_DOMAINS.stop - 1}')

    def _start(self, graph):
        graph.expected_exit_codes = {}
        try:
            graph.start()
        finally:
            if graph.domain is not None:
                self.graphs.append(graph)
        return graph

    def problems(self, graph):
        """Stop `graph` (once) and list what ended wrongly."""
        if id(graph) not in self.stopped:
            self.stopped[id(graph)] = graph.stop(grace=STOP_GRACE)
            ended = list(graph.ended) + list(graph.processes.values())
            if any((p.returncode or 0) < 0 for p in ended):
                clean_dead_shm_segments()
        problems = []
        for key, code in self.stopped[id(graph)].items():
            expected = graph.expected_exit_codes.get(key, 0)
            if code != expected:
                problems.append(f'{key} exited with {code}, expected {expected}')
        left = [key for key, p in graph.processes.items() if _pid_alive(p.pid)]
        if left:
            problems.append(f'still running after stop: {left}')
        return problems

    def stop(self, graph):
        """Stop `graph` now; AssertionError (with the outputs) if an exit code is wrong."""
        problems = self.problems(graph)
        if problems:
            raise AssertionError('; '.join(problems) + '\n' + self.outputs_text([graph]))

    def stop_all(self):
        return [p for graph in self.graphs for p in self.problems(graph)]

    def sections(self, graphs=None):
        for graph in self.graphs if graphs is None else graphs:
            for process in list(graph.ended) + list(graph.processes.values()):
                yield (f'output of {process.name} (pid {process.pid}, exit '
                       f'{process.returncode}, domain {graph.domain.id})', process.output())

    def outputs_text(self, graphs=None, tail=40):
        return '\n'.join(f'--- {title}\n' + '\n'.join(text.splitlines()[-tail:])
                         for title, text in self.sections(graphs))


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    setattr(item, f'rep_{report.when}', report)
    if report.when == 'call' and report.failed:
        starter = getattr(item, 'funcargs', {}).get('start_module_graph')
        if isinstance(starter, GraphStarter):
            for title, text in starter.sections():
                report.sections.append((f'Captured {title}', text))


@pytest.fixture
def start_graph(request):
    starter = GraphStarter()
    yield starter
    problems = starter.stop_all()
    failed = any(getattr(request.node, f'rep_{when}', None) is not None
                 and getattr(request.node, f'rep_{when}').failed for when in ('setup', 'call'))
    if failed or problems:
        for title, text in starter.sections():
            request.node.add_report_section('teardown', title, text)
    if problems:
        pytest.fail('; '.join(problems))


@pytest.fixture(scope='module')
def start_module_graph():
    starter = GraphStarter()
    yield starter
    problems = starter.stop_all()
    if problems:
        pytest.fail('; '.join(problems) + '\n' + starter.outputs_text())


@pytest.fixture
def free_domain():
    def pick():
        candidates = list(TEST_DOMAINS)
        random.shuffle(candidates)
        for domain in candidates:
            try:
                reserve_domain(domain).release()
            except RuntimeError:
                continue
            return domain
        pytest.skip(f'no free ROS domain in {TEST_DOMAINS.start}..{TEST_DOMAINS.stop - 1}')
    return pick
