"""The graph in realtime mode (the driver's absolute-deadline 500 Hz loop on the wall clock).

Timing on a shared 2-core machine is not ours to promise: the test only asks that the loop ran
the whole run with the controller in it and that a loose share of the periods closed in time,
and prints what it measured.
"""
import re

import pytest

IN_TIME_SHARE = 0.05  # of the periods: loose on purpose; runs here closed 19-68 %, a broken loop 0 %
RUN = 3.0             # s


@pytest.mark.timeout(90)
def test_realtime_loop_closes_most_periods_tolerant_of_load(start_graph):
    graph = start_graph(clock_mode='realtime', autostart=False,
                        params={'driver': {'duration': RUN}})
    graph.wait_ready(timeout=60)
    graph.begin()
    end = graph.wait_for_status(lambda s: s.finished, RUN + 30, f'the end of the {RUN} s run')
    steps = round(RUN / 0.002)
    assert end.step == steps
    driver = graph.processes['driver']
    assert driver.stop() == 0
    # the run summary is the driver's own report at its end (the share of periods closed in
    # time, which the benchmarks read too); DriverStatus counts late periods, not that share
    line = driver.wait_for_line(r'run summary \(realtime\)', 5)
    share = float(re.search(r'periods closed in time ([\d.]+) %', line).group(1)) / 100
    late = end.late_cycles
    print(f'\nrealtime {RUN} s: {steps} periods, {late} late ({end.missed_cycles} braked), '
          f'{share:.1%} closed in time; {line.split("]: ")[-1]}')
    assert late < steps and share >= IN_TIME_SHARE
