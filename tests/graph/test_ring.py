"""The reference ring of the benchmarks (fara_bringup.ring, run by scripts/bench/bench_graph.py):
it closes in three processes and in one, steps exactly the number of steps asked for, and its
driver refuses a bad step count in one line with exit code 2."""
import subprocess
import sys
from pathlib import Path

import pytest

from fara_bringup.domain import graph_environment, reserve_domain
from ftc_ros_common.exit_codes import EXIT_USAGE

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'scripts' / 'bench'))
from bench_graph import run_ring  # noqa: E402

STEPS = 500


@pytest.mark.timeout(120)
@pytest.mark.parametrize('composed', [False, True], ids=['three processes', 'one process'])
def test_the_ring_steps_as_often_as_asked(composed):
    result = run_ring(STEPS, composed)
    assert result['steps'] == STEPS and result['wall'] > 0
    assert result['steps_per_s'] == pytest.approx(STEPS / result['wall'])
    keys = {'container'} if composed else {'driver', 'observer', 'controller'}
    assert set(result['cpu_us_per_step']) == keys


def test_the_ring_driver_refuses_a_bad_step_count_in_one_line():
    with reserve_domain() as domain:
        done = subprocess.run([sys.executable, '-m', 'fara_bringup.ring', '--role', 'driver',
                               '--ros-args', '-p', 'steps:=0'], capture_output=True, text=True,
                              env=graph_environment(domain.id), timeout=60)
    assert done.returncode == EXIT_USAGE, done.stderr
    assert done.stderr.strip().splitlines() == [
        'RingDriver: configuration error: steps: must be an integer >= 1, got 0']
