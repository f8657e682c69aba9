"""The process entry point every node of the graph shares: start-up, spin, clean shutdown.

`run(NodeClass)` runs one node per process (each node's `main`); `run_nodes` runs several in one
process under one executor, as a ROS 2 component container does (fara_bringup.container, the
composed graph). Everything below holds for both.

- A malformed `--ros-args` or parameter file (rcl cannot parse it), a parameter the node does not
  have (a typo in a file), and a parameter set the node refuses (`ConfigurationError`, rclpy's
  parameter exceptions) end the process with one clear line on stderr and exit code 2, not a
  traceback.
- The node spins on `rclpy.experimental.EventsExecutor`, which costs a third of the CPU of the
  default executor per wake-up (measured with rclpy 7.1.6 on this machine). Its `spin()` does not
  return when rclpy's signal handlers shut the context down on SIGINT or SIGTERM (the process then
  spins at 100 % CPU for ever, seen with rclpy 7.1.6), so the loop is
  `spin_until_future_complete(stopping, timeout)`: the signal completes the future and wakes the
  executor, and the timeout bounds how long a stop can go unseen (spin_once per event cost
  `rclpy.ok()` and a Python round trip for every message).
- The executor spins in a thread of its own; the main thread waits for SIGINT or SIGTERM, which
  only set a flag that the spin loop checks between callbacks (rclpy's own handlers would shut
  the context down under a running callback, whose next publish then fails). Keeping the main
  thread in Python means a signal is handled at once whatever the executor does; if the executor
  has not come back STOP_TIMEOUT s later, the process leaves with exit code 1 instead of hanging.
- rclpy internals: the class of rcl's refusals and a node's parameter overrides have no public
  API in rclpy 7.1; `ftc_ros_common.rclpy_internals` holds the one place each is read.
- Parameters: a node declares those it reads only at start read-only (rclpy refuses a change at
  run time, "Trying to set a read-only parameter"); `use_sim_time`, which rclpy declares itself,
  is fixed here at the value the launcher gave (a change at run time is refused with a reason).
- After set-up, `gc.collect(); gc.freeze()` moves every object made so far out of the garbage
  collector's reach, which removes the 10-20 ms full-collection pauses seen in 500 Hz nodes.
- SIGINT and SIGTERM end the process with exit code 0 (or the node's own, `exit_code`) after
  the node is destroyed, within the spin timeout (0.1 s) plus the callback that runs. From the
  first of them on, both are ignored: the teardown is not cut short, only SIGKILL ends it sooner.
  A callback that raises ends the process with its traceback (exit code 1). A stop during
  start-up (from `run_nodes` on; not during the imports before it) ends the process the same
  way once the nodes are created.
- The process leaves from `run_nodes` itself, by `os._exit` once the nodes are destroyed and
  stdout and stderr are flushed: neither `rclpy.shutdown()` nor the interpreter's finalisation
  runs. Destroying the nodes is what the graph sees (their publishers, subscriptions and
  services leave it, and each node's own teardown runs: the recorder finalises its bag); what
  rclpy's shutdown would add is rcl's finalisation (its logging: the ROS log file may miss the
  lines of its last few seconds, which the console and /rosout had) and the context's
  on_shutdown callbacks (none in this graph); the DDS participant is not deleted by it either
  (its peers drop it when its lease runs out, and its shared-memory port is left as a killed
  process leaves it: docs/architecture.md, "Killing nodes"). Under heavy disk writes on this machine, rclpy's shutdown
  stalled for 1.7-4.6 s in 16 of 179 graph stops, holding the GIL (in `rclpy_logging_fini`,
  every other thread waiting on a lock), so that a launcher's 3 s grace ended in SIGKILL; 62
  stops under the same load without it took at most 0.2 s (SIGINT to `launch_graph.py --clock
  lockstep --duration 0` beside `dd` writing 3 GB files in a loop). The destruction of the nodes gets
  TEARDOWN_TIMEOUT s; past it, every thread's stack goes to stderr (faulthandler, which needs
  no GIL) and the process leaves with exit code 1.
"""
import faulthandler
import gc
import os
import signal
import sys
import threading
import traceback

import rclpy
import rclpy.logging
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from ftc_ros_common import scheduling
from ftc_ros_common.exit_codes import EXIT_RUN_FAILED, EXIT_USAGE
from ftc_ros_common.rclpy_internals import parameter_override_names, rcl_error

RCLError = rcl_error()

EXIT_CONFIGURATION = EXIT_USAGE        # ftc_ros_common.exit_codes: bad input, nothing was run
EXIT_STUCK = EXIT_RUN_FAILED            # the executor did not come back after a stop request
SPIN_TIMEOUT = 0.1  # s: the spin loop's checks of the stop flag and the context
STOP_TIMEOUT = 2.0  # s the executor may take to finish its callback after SIGINT/SIGTERM
TEARDOWN_TIMEOUT = 5.0  # s for destroying the nodes (a few ms normally)


class ConfigurationError(Exception):
    """A parameter or parameter file the node cannot run with; the message says which and why."""


def _first_line(err):
    return str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__


def _refuse_unknown_parameters(node):
    """rclpy ignores a parameter the node never declares, so a typo in a parameter file would
    pass unnoticed; refuse it instead (the overrides are what the files and -p gave)."""
    unknown = sorted(name for name in parameter_override_names(node)
                     if not node.has_parameter(name))
    if unknown:
        name = node.get_name()
        node.destroy_node()
        raise ConfigurationError(f'unknown parameter(s) {", ".join(unknown)} for node {name}')


def _declare_realtime_priority(node):
    """Every node process takes `realtime_priority` (ftc_ros_common.scheduling)."""
    if not node.has_parameter('realtime_priority'):
        node.declare_parameter('realtime_priority', 0, ParameterDescriptor(
            read_only=True, description='SCHED_FIFO priority of this process [1..99], 0 = the '
            'default scheduler; the launcher sets 50 for the driver and the controller of a '
            'realtime graph; refused by the system: one warning, and the node runs on'))
    priority = node.get_parameter('realtime_priority').value
    if not (isinstance(priority, int) and 0 <= priority <= scheduling.MAX_PRIORITY):
        raise ConfigurationError(f'realtime_priority: must be 0 (off) or 1..'
                                 f'{scheduling.MAX_PRIORITY}, got {priority!r}')


def _apply_scheduling(nodes):
    """Request SCHED_FIFO at the highest realtime_priority of the process's nodes, and say at
    start-up which scheduling the process got."""
    priority = max(node.get_parameter('realtime_priority').value for node in nodes)
    logger = nodes[0].get_logger()
    if not priority:
        policy, _ = scheduling.scheduling()
        logger.info(f'scheduling: {policy} (realtime_priority 0)')
        return
    granted, message = scheduling.request_fifo(priority)
    (logger.info if granted else logger.warning)(f'scheduling: {message}')


def _fix_use_sim_time(node):
    """use_sim_time is set by the launcher at start; refuse a change at run time with a reason
    (rclpy declares it writable, and switching a running node's clock would move its graph time,
    e.g. the injector's "now"). The callback runs before rclpy's TimeSource's, which were added
    earlier (rclpy calls the newest first)."""
    fixed = node.get_parameter('use_sim_time').value

    def refuse(params):
        for param in params:
            if param.name == 'use_sim_time' and param.value != fixed:
                return SetParametersResult(
                    successful=False, reason=f'use_sim_time is fixed at {fixed} by the launcher '
                    'at start; restart the node to change it')
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(refuse)


def _leave(code):
    """End the process now with `code` (see the module docstring: no finalisation)."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def run(node_class, args=None, name=None, exit_code=None):
    """Run `node_class()` in this process until SIGINT/SIGTERM, then end the process; exit 2 on
    a configuration error."""
    run_nodes([(name or node_class.__name__, node_class, {})], args, prog=name,
              exit_code=exit_code)


def run_nodes(nodes, args=None, prog=None, exit_code=None):
    """Run several nodes in this process under one executor, as a ROS 2 component container
    does (the composed graph, fara_bringup.container), then end the process: `nodes` is a list
    of (name, node_class, node_kwargs), created in that order; a configuration error of any ends
    the process (exit 2) naming that node. `exit_code()`, called after the teardown, gives the
    exit code of a stop (default 0)."""
    prog = prog or '+'.join(name for name, _, _ in nodes)
    # A stop request during start-up (the harness tearing down a graph still starting) is a
    # stop too: the nodes are created, destroyed at once and the process ends with exit code 0,
    # rather than dying by the signal inside a constructor.
    stop = threading.Event()
    stopping = Future()
    woken = []          # the executor, once there is one

    def request_stop(signum, frame):
        stop.set()
        if not stopping.done():
            stopping.set_result(signum)
        for executor in woken:
            executor.wake()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, request_stop)
    # rcl would log its own '[ERROR] [rcl]: Failed to parse global arguments' before ours.
    rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.FATAL)
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as err:
        print(f'{prog}: invalid ROS arguments or parameter file: {_first_line(err)}',
              file=sys.stderr)
        sys.exit(EXIT_CONFIGURATION)
    rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.UNSET)
    created = []
    for name, node_class, node_kwargs in nodes:
        try:
            node = node_class(**node_kwargs)
            _declare_realtime_priority(node)
            _refuse_unknown_parameters(node)
            _fix_use_sim_time(node)
        except (ConfigurationError, ParameterException, ValueError, RCLError) as err:
            # RCLError: the node's own cli_args (composed) could not be parsed.
            what = 'invalid ROS arguments or parameter file' if isinstance(err, RCLError) \
                else 'configuration error'
            for other in created:
                other.destroy_node()
            rclpy.try_shutdown()
            print(f'{name}: {what}: {_first_line(err)}', file=sys.stderr)
            sys.exit(EXIT_CONFIGURATION)
        created.append(node)
    _apply_scheduling(created)
    executor = EventsExecutor()
    woken.append(executor)
    for node in created:
        executor.add_node(node)
    failure = []

    def spin():
        try:
            while not stop.is_set() and rclpy.ok():
                executor.spin_until_future_complete(stopping, timeout_sec=SPIN_TIMEOUT)
        except ExternalShutdownException:
            pass
        except BaseException as err:  # a callback raised: end the process with its traceback
            failure.append(err)
        finally:
            stop.set()

    gc.collect()
    gc.freeze()
    spinner = threading.Thread(target=spin, name='executor', daemon=True)
    spinner.start()
    stop.wait()
    # Stopping now: a second SIGINT/SIGTERM must not cut the teardown short. An ignored signal
    # stays ignored through the interpreter's finalisation (which resets handled ones to the
    # default action) and the DDS library's exit handlers, where a stall of seconds was seen.
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    spinner.join(STOP_TIMEOUT)
    if spinner.is_alive():
        # The executor did not come back from a callback or a wait: leave rather than hang.
        print(f'{prog}: executor still busy {STOP_TIMEOUT} s after the stop request; exiting '
              'without a clean shutdown', file=sys.stderr, flush=True)
        _leave(EXIT_STUCK)
    faulthandler.dump_traceback_later(TEARDOWN_TIMEOUT, exit=True)
    for node in created:
        executor.remove_node(node)
        node.destroy_node()
    faulthandler.cancel_dump_traceback_later()
    if failure:
        _leave(_failure_code(failure[0]))
    _leave(0 if exit_code is None else exit_code())


def _failure_code(err):
    """Report what a callback raised, as the interpreter would have, and give its exit code:
    SystemExit's own (a message: printed, exit code 1), else the traceback and exit code 1."""
    if not isinstance(err, SystemExit):
        traceback.print_exception(err)
        return EXIT_RUN_FAILED
    if err.code is None or isinstance(err.code, int):
        return err.code or 0
    print(err.code, file=sys.stderr)
    return EXIT_RUN_FAILED
