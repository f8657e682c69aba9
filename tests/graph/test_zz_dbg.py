import pickle, sys
sys.path.insert(0, 'tests/graph')
from test_graph_loop_faults import loaded_cores, RUN, pytest
from ftc_interfaces.msg import FaultEstimate, DriverStatus
from sensor_msgs.msg import JointState

@pytest.mark.timeout(150)
def test_dbg(start_graph, loaded_cores):
    graph = start_graph(clock_mode='realtime', autostart=False, params={'driver': {'duration': RUN}})
    graph.wait_ready(timeout=60)
    est = graph.collect(FaultEstimate, '/ftc/fault_estimate')
    js = graph.collect(JointState, '/joint_states')
    tr = graph.collect(JointState, '/sim/true_joint_states')
    st = graph.collect(DriverStatus, '/sim/driver_status')
    cmd = graph.collect(JointState, '/joint_torque_command')
    from ftc_interfaces.msg import FaultSpec
    from ftc_interfaces.srv import InjectFault
    r = graph.call_service(InjectFault, '/ftc_fault_injector/inject_fault', InjectFault.Request(fault=FaultSpec(joint='joint_2', kind='bias', profile='constant', amplitude=40.0, start=4.0)))
    assert r.success
    graph.begin()
    graph.wait_for_status(lambda s: s.finished, RUN + 60, 'end')
    import time; time.sleep(1)
    def stamp(m): return round((m.header.stamp.sec + m.header.stamp.nanosec*1e-9)/0.002)
    out = dict(est=[(m.step, list(m.detected), list(m.torque_estimate), m.detection_suspended) for m in est],
               js=[(stamp(m), list(m.position), list(m.velocity), list(m.effort)) for m in js],
               tr=[(stamp(m), list(m.position), list(m.velocity), list(m.effort)) for m in tr],
               st=[(m.step, m.command_late, m.command_age, m.brakes_engaged, list(m.position_limit_hit), list(m.saturation_count)) for m in st],
               cmd=[(stamp(m), list(m.effort)) for m in cmd])
    pickle.dump(out, open('/tmp/dbg.pkl', 'wb'))
    print('\nDETECTED', any(m.detected[0] or m.detected[2] for m in est))
