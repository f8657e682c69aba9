"""fara_bringup.shm_ports: a domain's stale Fast DDS shared-memory ports are removed; a port
whose listener lives, and another domain's, are kept."""
import fcntl
import os

from fara_bringup.shm_ports import domain_ports, remove_stale_ports

DOMAIN = 150


def _make_port(shm_dir, port, lock_file=True):
    name = f'fastrtps_port{port}'
    (shm_dir / name).write_bytes(b'\0' * 64)
    (shm_dir / f'sem.{name}_mutex').write_bytes(b'\0' * 32)
    if lock_file:
        (shm_dir / f'{name}_el').write_bytes(b'')
    return name


def test_ports_without_a_listener_are_removed_and_a_held_one_is_kept(tmp_path):
    ports = list(domain_ports(DOMAIN))
    assert (ports[0], len(ports)) == (7400 + 250 * DOMAIN, 250)
    no_lock_file = _make_port(tmp_path, ports[11], lock_file=False)
    unlocked = _make_port(tmp_path, ports[13])
    held = _make_port(tmp_path, ports[15])
    other_domain = _make_port(tmp_path, ports[0] + 250 + 11, lock_file=False)
    holder = os.open(tmp_path / f'{held}_el', os.O_RDONLY)
    fcntl.flock(holder, fcntl.LOCK_EX)          # as a live listener does
    try:
        assert remove_stale_ports(DOMAIN, tmp_path) == [ports[11], ports[13]]
    finally:
        os.close(holder)
    left = sorted(path.name for path in tmp_path.iterdir())
    assert left == sorted([held, f'{held}_el', f'sem.{held}_mutex',
                           other_domain, f'sem.{other_domain}_mutex'])
    assert no_lock_file not in left and unlocked not in left


def test_a_domain_without_stale_ports_is_left_as_it_is(tmp_path):
    held = _make_port(tmp_path, domain_ports(DOMAIN)[11])
    holder = os.open(tmp_path / f'{held}_el', os.O_RDONLY)
    fcntl.flock(holder, fcntl.LOCK_EX)
    try:
        assert remove_stale_ports(DOMAIN, tmp_path) == []
    finally:
        os.close(holder)
    assert len(list(tmp_path.iterdir())) == 3
