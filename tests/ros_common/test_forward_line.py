"""The launcher's output (fara_bringup.processes.forward_line) beside a progress bar
(ftc_core.progress): the bar is erased before a forwarded line and drawn again below it."""
import io

from fara_bringup.processes import forward_line
from ftc_core.progress import Progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_a_forwarded_line_erases_the_bar_and_the_bar_comes_back_below_it():
    term = Terminal()
    bar = Progress(10.0, desc='run', unit='s', stream=term,
                   bar_format='{desc}: {n:.1f}/{total:g} s')
    bar.moveto(2.0)
    before = len(term.getvalue())
    forward_line('[driver] a node line', term)
    after = term.getvalue()[before:]
    bar.close()
    erased, rest = after.split('[driver] a node line\n')
    assert erased.startswith('\r') and erased.strip() == ''     # the bar's line blanked first
    assert rest.lstrip('\r').startswith('run: 2.0/10 s')        # then drawn again below

