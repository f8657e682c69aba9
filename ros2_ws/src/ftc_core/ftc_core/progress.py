"""A progress bar with the time left (tqdm) that also behaves in a log.

On a terminal, tqdm draws its bar in place with the elapsed time and the time left. Anywhere
else (a file, a pipe, a CI log) the same text is written as whole lines: one each 1/`line_count`
of the total (the last at the end), and one at least every `line_period` s of wall time; no
carriage returns. Lines other threads write through ``tqdm.write`` or inside
``tqdm.external_write_mode`` (``fara_bringup.processes.forward_line``) stay whole, and the bar
is redrawn below them.
"""
from __future__ import annotations

import io
import os
import sys
import time
from typing import TextIO

from tqdm import tqdm

__all__ = ['Progress']

_FALLBACK_SIZE = (100, 24)   # columns, rows


class Progress:
    """Progress over `total` units (cases, or s of graph time) on `stream` (default stderr).

    desc: the label before the bar; unit: the unit tqdm names in its rate; bar_format: tqdm's
    format string (its fields: n, total, percentage, elapsed, remaining, postfix, ...);
    enabled=False: nothing is written. `update` and `moveto` take a `note` shown after the
    times (tqdm's postfix).
    """

    def __init__(self, total: float, desc: str = '', unit: str = 'it',
                 stream: TextIO | None = None, enabled: bool = True,
                 bar_format: str | None = None, line_count: int = 20,
                 line_period: float | None = 30.0) -> None:
        if not total >= 0:
            raise ValueError(f'Progress: total must be >= 0, got {total!r}')
        if isinstance(line_count, bool) or not isinstance(line_count, int) or line_count < 1:
            raise ValueError(f'Progress: line_count must be an integer >= 1, got {line_count!r}')
        self.stream = stream if stream is not None else sys.stderr
        self.n: float = 0          # an int while every update is (the display shows it so)
        self.total, self.note = total, ''
        self._format = dict(prefix=desc, unit=unit, bar_format=bar_format)
        tty = enabled and hasattr(self.stream, 'isatty') and self.stream.isatty()
        self.lines = enabled and not tty
        # a terminal of no size (a pseudo-terminal nobody sized) would get no bar at all
        sized = tty and _columns(self.stream) > 0
        self._bar = tqdm(total=total, desc=desc, unit=unit, bar_format=bar_format,
                         file=self.stream, dynamic_ncols=sized,
                         ncols=None if sized else _FALLBACK_SIZE[0],
                         nrows=None if sized else _FALLBACK_SIZE[1]) if tty else None
        self._line_count, self._line_period = line_count, line_period
        self._start = time.monotonic()
        self._last_line = (-1, self._start)   # (share step, time) of the last line written

    def update(self, n: float = 1, note: str | None = None) -> None:
        """Advance by `n` units."""
        self.n += n
        if note is not None:
            self.note = note
        if self._bar is not None:
            if note is not None:
                self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(n)
        elif self.lines:
            self._write_line()

    def moveto(self, n: float, note: str | None = None) -> None:
        """Advance to `n` units (at most `total`)."""
        self.update(min(n, self.total) - self.n, note)

    def text(self) -> str:
        """The bar's text as it stands (tqdm's format_meter)."""
        return tqdm.format_meter(self.n, self.total, time.monotonic() - self._start,
                                 postfix=self.note or None, **self._format)

    def _write_line(self) -> None:
        step = int(self.n * self._line_count / self.total) if self.total else 0
        now = time.monotonic()
        due = self._line_period is not None and now - self._last_line[1] >= self._line_period
        if step > self._last_line[0] or due:
            self._last_line = (step, now)
            tqdm.write(self.text(), file=self.stream)

    def close(self) -> None:
        """End the bar (on a terminal the cursor goes to the next line)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _columns(stream: TextIO) -> int:
    """The width of the terminal `stream` is on (0: unknown)."""
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        return 0
