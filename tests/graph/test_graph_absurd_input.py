"""Well-formed but absurd or hostile input to the running graph: refused with a reason, or the
run ends with a non-zero exit; and what the graph exposes to the network.

- Fault requests that are well-formed but physically absurd (a bias of 1e9 N m, a 1e12 Hz sine,
  a start 1e300 s away) are refused by the injector with the bound they break
  (ftc_core.faults.check_fault_bounds); nothing is held and the loop steps on.
- A plant that becomes non-finite (a friction_scale of 1e6 makes it so within 3 steps) ends the
  driver with exit code 1 and one line naming the reason, and both runners (run_scenario.py,
  launch_graph.py) exit 1.
- Run-time parameter changes of the driver (dt = -1, clock_mode = bogus, watchdog_cycles = 0) and
  of use_sim_time on any node are refused with a reason, and the values stay.
- A burst of 1,000 concurrent InjectFault requests gets 1,000 replies; every fault held got a
  successful reply, and the requests beyond MAX_FAULTS are refused with the reason.
- No UDP socket of a running graph is bound to a non-loopback address, unless the network is
  opened on purpose (FTC_NETWORK=open), which the same check then sees.
"""
import ipaddress
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter, parameter_value_to_python

from refusals import assert_fault_refused, keeps_stepping
from fara_bringup.harness import wait_until
from ftc_core.faults import MAX_FAULTS
from ftc_core.scenario import load_scenario
from ftc_interfaces.msg import FaultSpec
from ftc_interfaces.srv import InjectFault, ListFaults
from ftc_ros_common import qos
from ftc_ros_common.exit_codes import EXIT_RUN_FAILED

REPO = Path(__file__).resolve().parents[2]
DIVERGING = {'model_error.friction_scale': 1e6}   # the plant is non-finite within 3 steps



@pytest.fixture(scope='module')
def graph(start_module_graph):
    graph = start_module_graph(clock_mode='lockstep')
    graph.wait_ready(timeout=60)
    return graph


def fault(**fields):
    spec = dict(joint='joint_2', kind='bias', profile='constant', amplitude=5.0, start=0.0)
    spec.update(fields)
    return FaultSpec(**spec)


# -- absurd faults --------------------------------------------------------------------------------

@pytest.mark.timeout(60)
@pytest.mark.parametrize('request_fault, needle', [
    (fault(amplitude=1e9), '|A| + |B| = 1e+09 N m of a bias on joint_2 exceeds 3 x its peak '
                           'torque, 687.6 N m'),
    (fault(offset=1e300), '|A| + |B| = 1e+300 N m'),
    (fault(profile='sine', frequency=1e12), 'frequency: 1e+12 Hz is not below the Nyquist rate '
                                            '250 Hz'),
    (fault(start=1e300), 'start: 1e+300 s after the request exceeds the maximum of 86400 s'),
], ids=['bias 1e9 N m', 'offset 1e300 N m', 'sine at 1e12 Hz', 'start 1e300 s'])
def test_absurd_fault_request_is_refused_with_the_bound(graph, request_fault, needle):
    assert_fault_refused(graph, request_fault, needle)


# -- a non-finite plant ---------------------------------------------------------------------------

@pytest.mark.timeout(60)
@pytest.mark.parametrize('clock_mode', ['lockstep', 'realtime'])
def test_non_finite_plant_ends_the_driver_with_exit_1_and_one_line(start_graph, clock_mode):
    graph = start_graph(clock_mode=clock_mode, nodes=('driver', 'observer', 'controller'),
                        params={'driver': DIVERGING})
    graph.expected_exit_codes['driver'] = EXIT_RUN_FAILED
    driver = graph.processes['driver']
    assert driver.popen.wait(30) == EXIT_RUN_FAILED, driver.output()
    # exit code 1 and one line on stderr (and the run summary) are the driver's documented
    # output when it ends on a diverged plant: nothing of it is left to ask once it has exited
    reasons = [line for line in driver.output().splitlines()
               if line.startswith('fara_sim_driver: plant state not finite at step ')]
    print(f'\n{reasons}')
    assert len(reasons) == 1, driver.output()
    assert 'plant stopped: plant state not finite' in driver.output()   # the run summary


def diverging_scenario(tmp_path):
    raw = dict(load_scenario('exp_single_fault').raw, duration=2.0, faults='none')
    raw['model_error'] = dict(raw['model_error'], friction_scale=DIVERGING[
        'model_error.friction_scale'])
    path = tmp_path / 'diverging.yaml'
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.timeout(150)
@pytest.mark.parametrize('script, options', [
    ('run_scenario.py', ['--out', 'OUT', '--controller', 'aftc_ssmc']),
    ('launch_graph.py', ['--clock', 'lockstep', '--scenario']),
])
def test_runner_exits_1_when_the_plant_becomes_non_finite(free_domain, tmp_path, script,
                                                          options):
    scenario = diverging_scenario(tmp_path)
    options = [str(tmp_path / 'runs') if o == 'OUT' else o for o in options]
    argv = [sys.executable, str(REPO / 'scripts' / script)]
    argv += [str(scenario)] + options if script == 'run_scenario.py' else options + [str(scenario)]
    result = subprocess.run(argv + ['--domain', str(free_domain())], capture_output=True,
                            text=True, timeout=120)
    output = result.stdout + result.stderr
    print(f'\n{script} exited {result.returncode}; stderr ends:\n'
          + '\n'.join(result.stderr.splitlines()[-3:]))
    assert result.returncode == EXIT_RUN_FAILED, output
    assert 'fara_sim_driver: plant state not finite at step' in output, output


# -- parameters at run time -----------------------------------------------------------------------

def set_parameter(graph, node, name, value):
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return graph.call_service(SetParameters, f'/{node}/set_parameters', request).results[0]


def get_parameter(graph, node, name):
    response = graph.call_service(GetParameters, f'/{node}/get_parameters',
                                  GetParameters.Request(names=[name]))
    return parameter_value_to_python(response.values[0])


@pytest.mark.timeout(60)
@pytest.mark.parametrize('node, name, value, needle', [
    ('fara_sim_driver', 'dt', -1.0, 'read-only'),
    ('fara_sim_driver', 'clock_mode', 'bogus', 'read-only'),
    ('fara_sim_driver', 'watchdog_cycles', 0, 'read-only'),
    ('fara_sim_driver', 'use_sim_time', True, 'use_sim_time is fixed at False by the launcher'),
    ('ftc_fault_injector', 'use_sim_time', False, 'use_sim_time is fixed at True'),
    ('ftc_fault_injector', 'dt', 0.01, 'read-only'),
    ('ftc_observer', 'use_sim_time', False, 'use_sim_time is fixed at True'),
    ('ftc_controller', 'use_sim_time', False, 'use_sim_time is fixed at True'),
])
def test_run_time_parameter_change_is_refused_with_a_reason(graph, node, name, value, needle):
    before = get_parameter(graph, node, name)
    result = set_parameter(graph, node, name, value)
    print(f'\n{node} {name} = {value!r}: refused: {result.reason}')
    assert not result.successful
    assert needle in result.reason, result.reason
    assert get_parameter(graph, node, name) == before != value
    keeps_stepping(graph, f'the refused {name} = {value!r}')


# -- a burst of service requests ------------------------------------------------------------------

BURST = 1000


@pytest.mark.timeout(180)
def test_a_burst_of_1000_inject_requests_gets_1000_replies(start_graph):
    graph = start_graph(clock_mode='lockstep', nodes=('injector',))
    graph.wait_ready(timeout=60)
    client = graph.probe.create_client(InjectFault, '/ftc_fault_injector/inject_fault',
                                       qos_profile=qos.SERVICES)
    assert client.wait_for_service(timeout_sec=10)
    futures = [client.call_async(InjectFault.Request(fault=fault(amplitude=0.01 * (i + 1))))
               for i in range(BURST)]   # every request sent before the first reply is awaited
    wait_until(lambda: all(f.done() for f in futures), 120,
               f'replies to {BURST} concurrent requests '
               f'({sum(f.done() for f in futures)} so far)', poll=0.2)
    responses = [f.result() for f in futures]
    accepted = [r for r in responses if r.success]
    refused = [r for r in responses if not r.success]
    held = graph.call_service(ListFaults, '/ftc_fault_injector/list_faults',
                              ListFaults.Request()).faults
    print(f'\n{len(responses)} replies to {BURST} requests: {len(accepted)} accepted, '
          f'{len(refused)} refused ({refused[0].message if refused else "-"}); '
          f'{len(held)} faults held')
    assert len(responses) == BURST
    assert sorted(r.id for r in accepted) == sorted(f.id for f in held)   # no fault without a reply
    assert len(held) == min(BURST, MAX_FAULTS)
    assert all('the maximum' in r.message for r in refused), refused[:3]
    graph.destroy_in_probe(client)


# -- network exposure -----------------------------------------------------------------------------

def udp_sockets(pid):
    """(address, port) of every UDP socket (IPv4 and IPv6) the process `pid` holds, from
    /proc/<pid>/net/udp{,6} and the socket inodes of /proc/<pid>/fd."""
    inodes = set()
    for fd in Path(f'/proc/{pid}/fd').iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue                     # closed meanwhile
        if target.startswith('socket:['):
            inodes.add(target[len('socket:['):-1])
    sockets = []
    for table, family in (('udp', socket.AF_INET), ('udp6', socket.AF_INET6)):
        lines = Path(f'/proc/{pid}/net/{table}').read_text().splitlines()[1:]
        for line in lines:
            fields = line.split()
            if fields[9] not in inodes:
                continue
            address, port = fields[1].split(':')
            packed = bytes.fromhex(address)
            # the kernel prints each 32-bit word of the address in host (little-endian) order
            packed = b''.join(packed[i:i + 4][::-1] for i in range(0, len(packed), 4))
            sockets.append((socket.inet_ntop(family, packed), int(port, 16)))
    return sockets


def loopback(address):
    return ipaddress.ip_address(address).is_loopback


@pytest.mark.timeout(90)
@pytest.mark.parametrize('network', ['default', 'open'])
def test_graph_sockets_are_bound_to_loopback_unless_opened(start_graph, network):
    env = {'FTC_NETWORK': 'open'} if network == 'open' else {}
    graph = start_graph(clock_mode='lockstep', env=env)
    graph.wait_ready(timeout=60)
    bound = {key: udp_sockets(process.pid) for key, process in graph.processes.items()}
    outside = {key: [s for s in sockets if not loopback(s[0])] for key, sockets in bound.items()}
    print(f'\n{network}: ' + '; '.join(f'{key} {len(bound[key])} UDP sockets, '
                                         f'{len(outside[key])} beyond loopback {outside[key][:3]}'
                                         for key in bound))
    assert all(bound.values()), f'a node holds no UDP socket: {bound}'
    if network == 'default':
        assert not any(outside.values()), f'sockets bound beyond loopback: {outside}'
    else:
        assert all(outside.values()), f'FTC_NETWORK=open left a node on loopback: {bound}'
