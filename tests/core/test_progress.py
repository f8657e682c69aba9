"""The progress bar (ftc_core.progress): tqdm's bar with the time left on a terminal, whole lines
at a bounded rate anywhere else, nothing when disabled."""
import io

import pytest

from ftc_core.progress import Progress


class Terminal(io.StringIO):
    """A stream that says it is a terminal (what tqdm draws on is then kept in the buffer)."""

    def isatty(self):
        return True


def test_off_a_terminal_whole_lines_per_twentieth_with_the_time_left():
    log = io.StringIO()
    bar = Progress(40, desc='tiny', unit='case', stream=log, line_count=20, line_period=None,
                   bar_format='{l_bar}{bar}| {n_fmt}/{total_fmt} cases [{elapsed}<{remaining}'
                              '{postfix}]')
    for i in range(40):
        bar.update(1, note=f'{i // 10} diverged, 0 errors')
    bar.close()
    text = log.getvalue()
    assert '\r' not in text and text.endswith('\n')
    lines = text.splitlines()
    assert len(lines) == 21            # the first case, then every second of 40, the last at the end
    assert lines[0].startswith('tiny:   2%|') and '1/40 cases [' in lines[0]
    assert lines[1].startswith('tiny:   5%|') and '2/40 cases [' in lines[1]
    assert lines[-1].startswith('tiny: 100%|') and '40/40 cases [' in lines[-1]
    assert all('<' in line for line in lines)   # elapsed < remaining: the time left
    assert lines[-1].endswith(', 3 diverged, 0 errors]')


def test_off_a_terminal_a_line_at_least_every_period():
    log = io.StringIO()
    bar = Progress(1000, stream=log, line_count=1, line_period=0.0)
    for _ in range(5):
        bar.update(1)
    assert len(log.getvalue().splitlines()) == 5


def test_moveto_follows_a_float_position_and_stops_at_the_total():
    log = io.StringIO()
    bar = Progress(20.0, desc='run', unit='s', stream=log, line_count=10, line_period=None,
                   bar_format='{desc}: {percentage:3.0f}%| {n:.2f}/{total:g} s')
    for t in (0.0, 0.5, 2.0, 2.1, 9.99, 25.0):
        bar.moveto(t)
    assert log.getvalue().splitlines() == ['run:   0%| 0.00/20 s', 'run:  10%| 2.00/20 s',
                                           'run:  50%| 9.99/20 s', 'run: 100%| 20.00/20 s']


def test_on_a_terminal_tqdm_draws_in_place_and_ends_the_line():
    term = Terminal()
    bar = Progress(3, desc='tiny', unit='case', stream=term)
    for _ in range(3):
        bar.update(1)
    bar.close()
    text = term.getvalue()
    assert '\r' in text and text.endswith('\n')
    assert text.rstrip('\n').split('\r')[-1].startswith('tiny: 100%|')


def test_disabled_writes_nothing():
    for stream in (io.StringIO(), Terminal()):
        bar = Progress(3, stream=stream, enabled=False)
        bar.update(3)
        bar.close()
        assert stream.getvalue() == ''


@pytest.mark.parametrize('kwargs, message', [
    (dict(total=-1), 'total must be >= 0'),
    (dict(total=1, line_count=0), 'line_count must be an integer >= 1'),
])
def test_bad_arguments_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Progress(stream=io.StringIO(), **kwargs)
