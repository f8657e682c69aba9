"""Private ROS domains: every graph and every test reserves its own ROS_DOMAIN_ID.

A domain is reserved by an exclusive `flock` on `<tmp>/fara_ftc_domains/<id>.lock`, held for as
long as the reservation lives; the kernel drops the lock with the process, so a crashed run frees
its domain. Ids are drawn from 100-199, clear of the default 0 and of low ids users set by hand
(Fast DDS accepts 0-232). Discovery stays on this machine through
`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`.
"""
import fcntl
import os
import random
import tempfile
from pathlib import Path

DOMAIN_RANGE = range(100, 200)
LOCK_DIR = Path(tempfile.gettempdir()) / 'fara_ftc_domains'


class DomainReservation:
    """An exclusive hold on one ROS domain id; release() or leave the `with` block to free it."""

    def __init__(self, domain_id, handle):
        self.id = domain_id
        self._handle = handle

    def release(self):
        if self._handle is not None:
            self._handle.close()  # closing the file drops the flock
            self._handle = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def _try_lock(domain_id):
    LOCK_DIR.mkdir(exist_ok=True)
    handle = open(LOCK_DIR / f'{domain_id}.lock', 'w')
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        return None
    return handle


def reserve_domain(domain_id=None):
    """Reserve `domain_id`, or a free id of DOMAIN_RANGE chosen at random when None."""
    if domain_id is not None:
        if not 0 <= domain_id <= 232:
            raise ValueError(f'ROS_DOMAIN_ID must be in 0..232, got {domain_id}')
        handle = _try_lock(domain_id)
        if handle is None:
            raise RuntimeError(f'ROS domain {domain_id} is in use by another graph on this machine')
        return DomainReservation(domain_id, handle)
    candidates = list(DOMAIN_RANGE)
    random.shuffle(candidates)
    for candidate in candidates:
        handle = _try_lock(candidate)
        if handle is not None:
            return DomainReservation(candidate, handle)
    raise RuntimeError(f'no free ROS domain in {DOMAIN_RANGE.start}..{DOMAIN_RANGE.stop - 1}')


def graph_environment(domain_id, base=None):
    """The environment of a graph's processes: private domain, localhost-only discovery."""
    env = dict(os.environ if base is None else base)
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy in favour of the range below
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0')
    return env
