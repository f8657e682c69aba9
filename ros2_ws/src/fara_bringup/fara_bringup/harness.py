"""The harness of tests and benchmarks of a running graph, apart from the launcher.

The launcher (fara_bringup.graph: Graph, GraphConfig) is what scripts/launch_graph.py and
scripts/run_scenario.py need to start, watch and stop a graph. What only a test or a benchmark
does is here: `HarnessGraph`, a Graph whose probe also watches any topic (`wait_for_message()`,
`wait_for_diagnostic()`: a /diagnostics status by name, `collect()`) and publishes into the
graph (`publisher()`, e.g. bad commands), and the helpers `by_step()` (messages keyed by the step
of their stamp, resends dropped), `wait_until()`, `child_pids()` (a process's children, from
the process table) and `pid_running()`.

It is a module of fara_bringup, not of tests/graph, because the benchmarks (scripts/bench/) and
the packaging test use it too. Topic names are the graph's (ftc_ros_common.names): a relative
name, or /clock and /diagnostics, resolves in the graph's namespace, as for its nodes.
"""
import os
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from fara_bringup.graph import Graph
from ftc_ros_common import names, qos, stamps


def by_step(messages, dt=0.002):
    """{step k: the first message stamped t_k} of messages with a header (a state the driver
    resent while it waited appears once)."""
    dt_ns = stamps.period_ns(dt)
    out = {}
    for msg in list(messages):
        out.setdefault(stamps.stamp_step(msg.header.stamp, dt_ns), msg)
    return out


def wait_until(condition, timeout, what, poll=0.02):
    """The first true value of `condition()` within `timeout` s; TimeoutError says `what`."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f'waited {timeout} s for {what}')
        time.sleep(poll)


def child_pids(pid):
    """PIDs of the live processes whose parent is `pid` (Linux /proc)."""
    children = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat') as fh:
                stat = fh.read()
        except OSError:
            continue   # ended meanwhile
        # pid (comm) state ppid ...: comm may hold spaces and parentheses, split after the last ')'
        fields = stat[stat.rindex(')') + 2:].split()
        if int(fields[1]) == pid and fields[0] != 'Z':
            children.append(int(entry))
    return sorted(children)


def pid_running(pid):
    """True while `pid` is a live process (an exited child not yet reaped counts as ended)."""
    try:
        with open(f'/proc/{pid}/stat') as fh:
            stat = fh.read()
    except OSError:
        return False
    return stat[stat.rindex(')') + 2:].split()[0] != 'Z'


class HarnessGraph(Graph):
    """A Graph whose probe also watches and publishes on the graph's topics (tests)."""

    def wait_for_message(self, msg_type, topic, predicate=lambda msg: True, timeout=10.0,
                         qos_profile=qos.CONTROL):
        """The first message on `topic` (received from now on) satisfying `predicate`.

        Raises TimeoutError saying what was waited for, how many messages came and the last one.
        """
        seen = []
        found = []
        cond = threading.Condition()

        def on_message(msg):
            with cond:
                seen.append(msg)
                if not found and predicate(msg):
                    found.append(msg)
                    cond.notify_all()

        sub = self.probe.create_subscription(msg_type, topic, on_message, qos_profile)
        try:
            with cond:
                if not cond.wait_for(lambda: found, timeout):
                    last = repr(seen[-1])[:400] if seen else 'none'
                    raise TimeoutError(f'no message on {topic} satisfied the condition within '
                                       f'{timeout} s ({len(seen)} received; last: {last})')
                return found[0]
        finally:
            self.destroy_in_probe(sub)

    def wait_for_diagnostic(self, name, predicate=lambda status: True, timeout=10.0):
        """The first DiagnosticStatus named `name` on the graph's /diagnostics (from now on)
        satisfying `predicate`; TimeoutError as wait_for_message."""
        def matching(msg):
            return [st for st in msg.status if st.name == name and predicate(st)]
        msg = self.wait_for_message(DiagnosticArray, names.DIAGNOSTICS, matching, timeout,
                                    qos.DIAGNOSTICS)
        return matching(msg)[0]

    def publisher(self, msg_type, topic, qos_profile=qos.CONTROL, subscribers=1, timeout=10.0):
        """A publisher of the probe on `topic`, returned once `subscribers` subscriptions are
        matched (so that what it publishes next is received). It lives until the graph stops."""
        pub = self.probe.create_publisher(msg_type, topic, qos_profile)
        wait_until(lambda: pub.get_subscription_count() >= subscribers, timeout,
                   f'{subscribers} subscription(s) on {topic}')
        return pub

    def collect(self, msg_type, topic, qos_profile=qos.CONTROL, publishers=1, timeout=10.0):
        """A list that receives every message on `topic` until the graph stops; returns once
        the subscription is matched with `publishers` publishers (so nothing after is missed)."""
        messages = []
        sub = self.probe.create_subscription(msg_type, topic, messages.append, qos_profile)
        deadline = time.monotonic() + timeout
        while sub.get_publisher_count() < publishers:
            if time.monotonic() > deadline:
                raise TimeoutError(f'{topic}: {sub.get_publisher_count()} publisher(s) matched '
                                   f'within {timeout} s, {publishers} expected')
            time.sleep(0.01)
        return messages
