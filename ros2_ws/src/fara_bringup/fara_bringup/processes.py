"""One child process of a graph: started in its own session, its output captured line by line.

Each child's output is read line by line by a thread of its own; `forward_line` writes a whole
line to the launcher's stdout in one write under tqdm's lock, so the lines of children printing
at the same time never run together (print() writes the text and the newline separately, and
two threads' writes interleave between them). A progress bar on a terminal (ftc_core.progress,
tqdm) stays on the last line: a forwarded line first erases it and then draws it again below
itself (tqdm.external_write_mode).

Each child runs in a new session (`start_new_session`), so a Ctrl-C in the terminal reaches only
the launcher, which then stops its children itself, by their PIDs: SIGINT first (the nodes shut
down cleanly), SIGTERM after a grace time, SIGKILL as the last resort. Nothing else is signalled.
"""
import re
import signal
import subprocess
import sys
import threading
import time

from tqdm import tqdm


def forward_line(text, stream=None):
    """Write `text` and its newline to `stream` (default sys.stdout) as one write under the lock
    shared by every forwarding thread and tqdm's bars, and flush: the line is whole on the
    launcher's output, and a bar on the terminal is redrawn below it."""
    stream = stream or sys.stdout
    with tqdm.external_write_mode(file=stream):
        stream.write(text + '\n')
        stream.flush()


class ManagedProcess:
    """A started child; `lines` holds everything it printed (stdout and stderr merged)."""

    def __init__(self, name, argv, env, on_line=None):
        self.name = name
        self.argv = list(argv)
        self.lines = []
        self._cond = threading.Condition()
        self._on_line = on_line
        self.popen = subprocess.Popen(self.argv, env=env, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      text=True, bufsize=1, start_new_session=True)
        self._reader = threading.Thread(target=self._read, name=f'{name}-output', daemon=True)
        self._reader.start()

    @property
    def pid(self):
        return self.popen.pid

    @property
    def returncode(self):
        return self.popen.poll()

    def alive(self):
        return self.popen.poll() is None

    def _read(self):
        for line in self.popen.stdout:
            line = line.rstrip('\n')
            with self._cond:
                self.lines.append(line)
                self._cond.notify_all()
            if self._on_line is not None:
                self._on_line(self.name, line)
        with self._cond:
            self._cond.notify_all()

    def wait_for_line(self, pattern, timeout, since=0):
        """The first line matching the regex `pattern` (already printed or within `timeout` s),
        from line `since` on (a count of `lines` taken before: what came after it).

        Raises TimeoutError saying what was waited for and the last lines seen.
        """
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        checked = since
        with self._cond:
            while True:
                for line in self.lines[checked:]:
                    if regex.search(line):
                        return line
                checked = len(self.lines)
                left = deadline - time.monotonic()
                if left <= 0 or (not self.alive() and not self._reader.is_alive()):
                    tail = '\n'.join(self.lines[-15:]) or '(no output)'
                    state = 'running' if self.alive() else f'exited with {self.returncode}'
                    raise TimeoutError(f'{self.name} ({state}) printed no line matching '
                                       f'{pattern!r} within {timeout} s; last lines:\n{tail}')
                self._cond.wait(min(left, 0.5))

    def output(self):
        with self._cond:
            return '\n'.join(self.lines)

    def send(self, sig):
        """Send `sig` to this child (by its PID) if it still runs."""
        if self.alive():
            self.popen.send_signal(sig)

    def stop(self, grace=3.0):
        """Stop this process (SIGINT, then SIGTERM, then SIGKILL); returns its exit code."""
        return stop_all([self], grace)[self.name]


def stop_all(processes, grace=3.0):
    """Stop every process together within grace + 2 s; returns {name: exit code}.

    SIGINT to all at once, SIGTERM to those still running after `grace` s, SIGKILL one second
    later. A process that needed SIGKILL shows a negative exit code.
    """
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 1.0), (signal.SIGKILL, 1.0)):
        running = [p for p in processes if p.alive()]
        if not running:
            break
        for p in running:
            p.send(sig)
        deadline = time.monotonic() + wait
        for p in running:
            try:
                p.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    codes = {}
    for p in processes:
        p.popen.wait()
        p._reader.join(2.0)
        codes[p.name] = p.popen.returncode
    return codes
