"""Checks the bad-input graph tests share: the loop steps on, and a refused fault request
changes nothing (test_graph_bad_input.py, test_graph_absurd_input.py)."""
from ftc_interfaces.srv import InjectFault, ListFaults

STEPS_AFTER = 100   # steps the loop must advance after a bad input (0.2 s of graph time)


def keeps_stepping(graph, what, steps=STEPS_AFTER):
    """The driver steps `steps` further from now (DriverStatus.step)."""
    k = graph.status.step
    graph.wait_for_status(lambda s: s.step >= k + steps, 20,
                          f'{steps} more steps after {what} (from step {k})')


def assert_fault_refused(graph, request_fault, needle):
    """InjectFault refuses `request_fault` naming `needle`; the injector's set stays empty and
    the loop steps on."""
    response = graph.call_service(InjectFault, '/ftc_fault_injector/inject_fault',
                                  InjectFault.Request(fault=request_fault))
    print(f'\nrefused: {response.message}')
    assert not response.success and response.id == 0
    assert needle in response.message, response.message
    held = graph.call_service(ListFaults, '/ftc_fault_injector/list_faults',
                              ListFaults.Request()).faults
    assert list(held) == [], f'a refused request changed the set: {held}'
    keeps_stepping(graph, 'the refused request')
