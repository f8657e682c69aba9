"""ftc_ros_common.node_main: how a node process ends after SIGINT, run as a real process.

Each test starts one small node under `run()` on a domain of its own, waits until it spins,
sends SIGINT and reads the exit code and stderr.
"""
import signal
import subprocess
import sys
import time

import pytest

from fara_bringup.domain import graph_environment, reserve_domain
from ftc_ros_common.node_main import TEARDOWN_TIMEOUT

# A node that says when it spins; its teardown is what each test varies.
PROGRAM = '''
import sys, time
import rclpy
import rclpy.node
from ftc_ros_common.node_main import run

class Probe(rclpy.node.Node):
    def __init__(self):
        print('constructing', flush=True)
        time.sleep(float(sys.argv[3]))     # a slow start-up when long
        super().__init__('node_main_probe')
        # rclpy's shutdown runs the context's on_shutdown callbacks: a stalled one when long
        self.context.on_shutdown(lambda: time.sleep(float(sys.argv[4])))
        self.create_timer(0.01, self._ready)
        self._said = False

    def _ready(self):
        if not self._said:
            print('spinning', flush=True)
            self._said = True

    def destroy_node(self):
        time.sleep(float(sys.argv[1]))     # a stalled teardown when long
        return super().destroy_node()

run(Probe, [sys.argv[0]], name='node_main_probe', exit_code=lambda: int(sys.argv[2]))
'''


@pytest.fixture
def start():
    started = []
    reservation = reserve_domain()

    def launch(destroy_seconds, exit_code, construct_seconds=0.0, until='spinning',
               shutdown_seconds=0.0):
        proc = subprocess.Popen(
            [sys.executable, '-c', PROGRAM, str(destroy_seconds), str(exit_code),
             str(construct_seconds), str(shutdown_seconds)],
            env=graph_environment(reservation.id), stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
        started.append(proc)
        for line in proc.stdout:
            if line.strip() == until:
                return proc
        raise AssertionError(f'the node never said {until!r}: {proc.stderr.read()}')
    yield launch
    for proc in started:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
    reservation.release()


def _stop(proc, timeout):
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=timeout)
    return proc.returncode, err, time.monotonic() - sent


def test_a_stop_ends_the_process_with_the_nodes_exit_code(start):
    code, err, _ = _stop(start(destroy_seconds=0.0, exit_code=7), timeout=20)
    assert code == 7, err


def test_a_stop_during_start_up_ends_the_process_cleanly(start):
    code, err, _ = _stop(start(destroy_seconds=0.0, exit_code=0, construct_seconds=2.0,
                               until='constructing'), timeout=20)
    assert code == 0, err


def test_a_stalled_teardown_ends_the_process_with_the_stacks_on_stderr(start):
    code, err, took = _stop(start(destroy_seconds=3 * TEARDOWN_TIMEOUT, exit_code=0),
                            timeout=3 * TEARDOWN_TIMEOUT)
    assert code == 1, err
    assert 'Timeout' in err and 'destroy_node' in err, err
    assert took < 2 * TEARDOWN_TIMEOUT, f'{took:.1f} s from SIGINT to exit'
    print(f'\nstalled teardown: exit {code} {took:.2f} s after SIGINT')


def test_the_process_leaves_without_waiting_for_rclpys_shutdown(start):
    # rclpy.shutdown() runs the context's on_shutdown callbacks; node_main never calls it (its
    # docstring: a stall of seconds there, under disk load)
    code, err, took = _stop(start(destroy_seconds=0.0, exit_code=5, shutdown_seconds=30.0),
                            timeout=20)
    assert code == 5, err
    assert took < 10, f'{took:.1f} s from SIGINT to exit'
    print(f'\nwith a 30 s on_shutdown callback: exit {code} {took:.2f} s after SIGINT')
