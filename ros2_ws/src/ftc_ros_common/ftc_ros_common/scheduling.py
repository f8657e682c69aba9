"""Real-time scheduling of a node process, as ros2_control's controller manager asks for it.

The controller manager requests SCHED_FIFO (priority 50) for its update loop and, where the
system refuses, runs on with one warning. The loop-critical nodes here (the driver and the
controller) do the same through their `realtime_priority` parameter, which the launcher sets to
50 for a realtime graph (fara_bringup.graph, GraphConfig.fifo): node_main applies it to every
thread of the process (the threads it creates later inherit it) before the executor spins.
0 keeps the default scheduler. Lockstep graphs keep it at 0: they run flat out, and busy
SCHED_FIFO processes would starve every other process on the machine (the recorder among them).

Memory is not locked (mlockall): nothing in the loop pages on this machine, so locking would buy
nothing measurable here.

`sleep_until(deadline_ns)` is the absolute-deadline sleep of a realtime loop (the driver's):
clock_nanosleep with TIMER_ABSTIME on CLOCK_MONOTONIC, through ctypes on Python 3.11, which has
no time.clock_nanosleep.
"""
import ctypes
import ctypes.util
import os
import time

MAX_PRIORITY = 99


def scheduling():
    """(policy name, priority) of the calling thread."""
    policy = os.sched_getscheduler(0)
    names = {os.SCHED_OTHER: 'SCHED_OTHER', os.SCHED_FIFO: 'SCHED_FIFO', os.SCHED_RR: 'SCHED_RR'}
    return names.get(policy, str(policy)), os.sched_getparam(0).sched_priority


def request_fifo(priority):
    """Put every thread of this process under SCHED_FIFO `priority` (1..99).

    Returns (granted, message): the message says what the process got and what it means for a
    500 Hz loop. A refusal (no root, no CAP_SYS_NICE, no rtprio limit) changes nothing.
    """
    if not 1 <= priority <= MAX_PRIORITY:
        raise ValueError(f'realtime_priority must be 0 (off) or 1..{MAX_PRIORITY}, got {priority}')
    param = os.sched_param(priority)
    try:
        for tid in sorted(int(t) for t in os.listdir('/proc/self/task')):
            try:
                os.sched_setscheduler(tid, os.SCHED_FIFO, param)
            except ProcessLookupError:
                pass                # a thread that ended meanwhile
    except PermissionError:
        for tid in os.listdir('/proc/self/task'):    # undo a partial change
            try:
                os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
        return False, (f'SCHED_FIFO priority {priority} refused (it needs root, CAP_SYS_NICE or '
                       'an rtprio limit): running on the default scheduler, so on a loaded '
                       'machine the 500 Hz loop will miss periods (counted as late, held or '
                       'braked; docs/performance.md)')
    return True, (f'SCHED_FIFO priority {priority}: the loop pre-empts ordinary processes, so '
                  'it closes in time on a loaded machine')


class _Timespec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


def _make_sleep_until():
    """sleep_until(deadline_ns) on CLOCK_MONOTONIC (time.monotonic_ns's clock)."""
    if hasattr(time, 'clock_nanosleep'):   # not in Python 3.11
        def sleep_until(deadline_ns):
            time.clock_nanosleep(time.CLOCK_MONOTONIC, time.TIMER_ABSTIME, deadline_ns)
        return sleep_until
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
        nanosleep = libc.clock_nanosleep
        nanosleep.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec),
                              ctypes.c_void_p]
        nanosleep.restype = ctypes.c_int
    except (OSError, AttributeError):
        def sleep_until(deadline_ns):
            delay = deadline_ns - time.monotonic_ns()
            if delay > 0:
                time.sleep(delay / 1e9)
        return sleep_until
    timer_abstime = 1   # TIMER_ABSTIME on Linux

    def sleep_until(deadline_ns):
        ts = _Timespec(*divmod(deadline_ns, 1_000_000_000))
        while nanosleep(time.CLOCK_MONOTONIC, timer_abstime, ctypes.byref(ts), None) == 4:
            pass     # EINTR: a signal woke us; sleep on to the same deadline
    return sleep_until


sleep_until = _make_sleep_until()
