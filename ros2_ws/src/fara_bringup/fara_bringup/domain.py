"""Private ROS domains: every graph and every test reserves its own ROS_DOMAIN_ID.

A domain is reserved by an exclusive `flock` on `<tmp>/fara_ftc_domains/<id>.lock`, held for as
long as the reservation lives; the kernel drops the lock with the process, so a crashed run frees
its domain. Ids are drawn from 100-199, clear of the default 0 and of low ids users set by hand
(Fast DDS accepts 0-232). A reservation first removes the domain's stale Fast DDS shared-memory
ports, which a killed process can leave and which hang the next node to take one
(fara_bringup.shm_ports); `DomainReservation.stale_ports` lists those removed.

Network exposure (docs/architecture.md, "Network exposure"): every socket of the graph is bound
to loopback. The environment points Fast DDS at a profile written here
(`FASTRTPS_DEFAULT_PROFILES_FILE`) whose default participant uses shared memory and a UDPv4
transport with the interface allowlist 127.0.0.1 instead of the builtin transports (Fast DDS
otherwise binds its UDP sockets to every interface). A graph on UDP only
(`FASTDDS_BUILTIN_TRANSPORTS=UDPv4`, for experiments that kill nodes) gets the profile without
shared memory. Discovery then runs on unicast to 127.0.0.1 (initial peers), with
`ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT` so that rmw_fastrtps takes it from the profile.
`FTC_NETWORK=open` opens the graph on purpose: no profile, discovery on the subnet. A
`FASTRTPS_DEFAULT_PROFILES_FILE` of the user's own is left as it is (it then decides the
transports; discovery stays on localhost).
"""
import fcntl
import os
import random
import tempfile
from pathlib import Path

from fara_bringup.shm_ports import remove_stale_ports

DOMAIN_RANGE = range(100, 200)
LOCK_DIR = Path(tempfile.gettempdir()) / 'fara_ftc_domains'
NETWORK_MODES = ('loopback', 'open')   # values of FTC_NETWORK; loopback is the default
PROFILES_FILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'   # Fast DDS 2.x reads this one
_TRANSPORT = {
    'udp': """      <transport_descriptor>
        <transport_id>ftc_loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>""",
    'shm': """      <transport_descriptor>
        <transport_id>ftc_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>""",
}
_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<!-- Written by fara_bringup.domain: every participant of the graph on loopback only. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
{descriptors}
    </transport_descriptors>
    <participant profile_name="ftc_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
{ids}
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


class DomainReservation:
    """An exclusive hold on one ROS domain id; release() or leave the `with` block to free it.

    `share()` gives a second holder of the same reservation (two graphs in one domain, under two
    namespaces): the domain is free once every holder has released it."""

    def __init__(self, domain_id, handle, stale_ports=()):
        self.id = domain_id
        self._handle = handle
        self.stale_ports = list(stale_ports)   # removed at the reservation (shm_ports)

    def share(self):
        """Another holder of this reservation, released on its own. The flock belongs to the
        open file, which a duplicated descriptor shares: the kernel drops it with the last one."""
        if self._handle is None:
            raise RuntimeError(f'ROS domain {self.id}: the reservation was released; nothing '
                               'to share')
        return DomainReservation(self.id, os.fdopen(os.dup(self._handle.fileno()), 'w'))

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
        return DomainReservation(domain_id, handle, remove_stale_ports(domain_id))
    candidates = list(DOMAIN_RANGE)
    random.shuffle(candidates)
    for candidate in candidates:
        handle = _try_lock(candidate)
        if handle is not None:
            return DomainReservation(candidate, handle, remove_stale_ports(candidate))
    raise RuntimeError(f'no free ROS domain in {DOMAIN_RANGE.start}..{DOMAIN_RANGE.stop - 1}')


def loopback_profile(transports=('shm', 'udp')):
    """The path of the Fast DDS profile that binds a participant to loopback, with the
    `transports` given (written once, atomically, in LOCK_DIR)."""
    text = _PROFILE.format(
        descriptors='\n'.join(_TRANSPORT[t] for t in transports),
        ids='\n'.join(f'          <transport_id>ftc_{"loopback_udp" if t == "udp" else t}'
                      '</transport_id>' for t in transports))
    LOCK_DIR.mkdir(exist_ok=True)
    path = LOCK_DIR / f'loopback_{"_".join(transports)}.xml'
    if not path.is_file() or path.read_text() != text:
        tmp = path.with_name(f'{path.name}.{os.getpid()}')
        tmp.write_text(text)
        os.replace(tmp, path)
    return path


def network_environment(base=None):
    """The two variables that keep a participant on loopback, or open it (FTC_NETWORK=open),
    for the environment `base` (default os.environ): {name: value, or None to remove it}.
    ValueError for an unknown FTC_NETWORK."""
    env = os.environ if base is None else base
    mode = env.get('FTC_NETWORK') or 'loopback'
    if mode not in NETWORK_MODES:
        raise ValueError(f'FTC_NETWORK must be one of {", ".join(NETWORK_MODES)}, got {mode!r}')
    profile = env.get(PROFILES_FILE_VARIABLE)
    if profile and Path(profile).parent != LOCK_DIR:
        # the user's own Fast DDS profile: it decides the transports
        return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST' if mode == 'loopback' else 'SUBNET'}
    if mode == 'open':
        return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', PROFILES_FILE_VARIABLE: None}
    udp_only = env.get('FASTDDS_BUILTIN_TRANSPORTS') == 'UDPv4'
    # SYSTEM_DEFAULT: rmw_fastrtps then takes discovery and transports from the profile alone
    # (with LOCALHOST it adds a UDPv4 transport of its own, bound to every interface).
    return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
            PROFILES_FILE_VARIABLE: str(loopback_profile(('udp',) if udp_only
                                                         else ('shm', 'udp')))}


def apply_network(env, base=None):
    """Set (or remove) in the mapping `env` the variables of network_environment(base)."""
    for name, value in network_environment(base).items():
        if value is None:
            env.pop(name, None)
        else:
            env[name] = value


def graph_environment(domain_id, base=None):
    """The environment of a graph's processes: private domain, discovery on this machine and
    sockets on loopback (network_environment)."""
    env = dict(os.environ if base is None else base)
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated in Jazzy in favour of the range below
    env.update(ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0')
    apply_network(env, dict(env))
    return env
