"""The progress bar (ftc_core.progress): tqdm's bar with the time left on a terminal, whole lines
at a bounded rate anywhere else, nothing when disabled."""
import io
import os
import select
import time

import pytest

from ftc_core.progress import Progress


def _read_until(fd, wanted, timeout):
    """What the terminal `fd` received, read until it holds `wanted` (or `timeout` s passed):
    a pseudo-terminal passes the bytes on when it does, not at once."""
    text, deadline = '', time.monotonic() + timeout
    while wanted not in text and time.monotonic() < deadline:
        if select.select([fd], [], [], 0.1)[0]:
            text += os.read(fd, 65536).decode(errors='replace')
    return text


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


def test_a_pseudo_terminal_of_no_size_still_gets_the_bar():
    """os.openpty() gives a terminal of 0 x 0 (as a CI runner's may be): tqdm alone would hide
    the bar there."""
    master, slave = os.openpty()
    try:
        with os.fdopen(slave, 'w', closefd=False) as term:
            assert term.isatty() and os.get_terminal_size(slave).columns == 0
            bar = Progress(2, desc='tiny', unit='case', stream=term)
            bar.update(2)
            bar.close()
        text = _read_until(master, '2/2', timeout=5.0)
    finally:
        os.close(master)
        os.close(slave)
    assert 'tiny: 100%|' in text and '2/2' in text
