"""A domain left with the shared-memory ports of a killed process (fara_bringup.shm_ports):
its next graph comes up, because the reservation removes them.

The files are those a SIGKILLed node left on this machine: a port segment, its mutex (a POSIX
named semaphore) at 0, that is held, and no lock file. Before the fix, the node that took the
port's participant id waited on the mutex for ever and the graph was never ready.
"""
from pathlib import Path

import pytest

from fara_bringup.shm_ports import domain_ports

SHM = Path('/dev/shm')
# glibc's sem_t as the killed process left it: value 0 (held), then its private flag word
HELD_MUTEX = bytes(8) + b'\x80' + bytes(23)


@pytest.mark.skipif(not SHM.is_dir(), reason='no /dev/shm')
def test_a_graph_comes_up_on_a_domain_with_a_killed_process_s_ports(start_graph, free_domain):
    domain = free_domain()
    # the user-data unicast port of participant ids 1-4: the graph's nodes take some of them
    ports = [domain_ports(domain).start + 11 + 2 * pid for pid in range(1, 5)]
    for port in ports:
        name = f'fastrtps_port{port}'
        (SHM / f'{name}_el').unlink(missing_ok=True)
        (SHM / name).write_bytes(bytes(52400))
        (SHM / f'sem.{name}_mutex').write_bytes(HELD_MUTEX)
    graph = start_graph(clock_mode='lockstep', domain_id=domain)
    assert sorted(graph.domain.stale_ports) == ports
    graph.wait_for_status(lambda s: s.step >= 50, 60, 'step 50')
