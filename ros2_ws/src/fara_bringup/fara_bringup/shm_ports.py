"""Stale Fast DDS shared-memory ports of a domain, removed when the domain is reserved.

Fast DDS's shared-memory transport gives each participant's port a segment in /dev/shm
(`fastrtps_port<N>`), a named semaphore that is the port's mutex (`sem.fastrtps_port<N>_mutex`)
and a lock file (`fastrtps_port<N>_el`) on which the port's listener holds an exclusive flock for
as long as it lives. A process SIGKILLed while it holds the port's mutex leaves the semaphore at
0; when the lock file is gone as well, the next participant of the domain that takes the same
participant id opens that port and waits on its mutex for ever: its node never comes up (seen on
this machine: domain 167 hung one node at every start, the injector or the observer, until the
files of one port, left by a killed process 90 minutes before, were removed).

`remove_stale_ports(domain_id)` removes the files of every port of the domain whose listener is
gone, as `fastdds shm clean` does for the whole machine: the port's number is in the domain's
range of RTPS ports (7400 + 250 domain .. + 249), and no process holds the flock of its lock
file (or the lock file is missing). A port in use keeps its flock, so a participant of another
program on the same domain is left alone; a sender that still maps a removed segment keeps its
mapping (unlinking removes the name only).
"""
import fcntl
import os
from pathlib import Path

SHM_DIR = Path('/dev/shm')
PORT_BASE = 7400            # RTPS well-known ports: PB + DG * domain + offset
DOMAIN_GAIN = 250


def domain_ports(domain_id):
    """Every RTPS port number of `domain_id` (multicast and unicast, every participant id)."""
    first = PORT_BASE + DOMAIN_GAIN * domain_id
    return range(first, first + DOMAIN_GAIN)


def _port_files(port, shm_dir):
    segment = shm_dir / f'fastrtps_port{port}'
    return segment, shm_dir / f'{segment.name}_el', shm_dir / f'sem.{segment.name}_mutex'


def _listener_alive(lock_file):
    """Whether a process holds the exclusive flock of the port's lock file."""
    try:
        fd = os.open(lock_file, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)      # closing drops a lock taken here
    return False


def remove_stale_ports(domain_id, shm_dir=SHM_DIR):
    """Remove the files of the ports of `domain_id` that no living listener holds; returns the
    port numbers removed."""
    removed = []
    for port in domain_ports(domain_id):
        files = _port_files(port, shm_dir)
        if not any(path.exists() for path in files) or _listener_alive(files[1]):
            continue
        for path in files:
            path.unlink(missing_ok=True)
        removed.append(port)
    return removed
