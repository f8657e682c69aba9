"""Bags of the graph's topics made from a RunRecord, written with the project's own writer
(ftc_bag.writing), as the graph would publish them (docs/architecture.md):

    step k (0 <= k < N):  /sim/true_joint_states  q[k], dq[k], effort tau_applied[k-1]
                          /joint_states           q_meas[k], velocity 0, effort
                                                  sat(tau_cmd[k-1]) = tau_applied + true fault
                          /sim/driver_status      counters (late cycles at `late_steps`)
                          /ftc/fault_estimate     phi_hat, filtered, torque estimate, detected
                          /joint_torque_command   tau_cmd[k]
                          /ftc/controller_state   law, desired state qd[k], dqd[k]
                          /desired_joint_states   qd[k], dqd[k], only if asked for (the
                                                  desired state of an older graph's bags)
    once at t = 0:        /ftc/active_faults      the faults (start = onset)

Step 0 is published `resend` times (the driver resends the state it waits on; the nodes answer
each copy). `namespace` writes every topic under it (/arm1/joint_states, ...), as a recorder
of a graph launched with --namespace records them. The last row's state is the final state the driver ends on, so a reader gets rows
0 .. N-2 (the plant integrated them). CDR bytes come from rosbags' serializer (exact, as the
bytes a subscription receives). Used by tests/graph/test_analysis.py and
scripts/bench/bench_analyze_bag.py.
"""
import math

import numpy as np

from ftc_core.classification import CLASSES
from ftc_bag.metadata import run_metadata
from ftc_bag.qos import qos_dict
from ftc_bag.writing import BagWriter
from ftc_ros_common.names import from_root

ALL_TOPICS = ('/sim/true_joint_states', '/joint_states', '/sim/driver_status',
              '/ftc/fault_estimate', '/joint_torque_command', '/ftc/controller_state',
              '/ftc/active_faults')
TYPES = {'/sim/true_joint_states': 'sensor_msgs/msg/JointState',
         '/joint_states': 'sensor_msgs/msg/JointState',
         '/desired_joint_states': 'sensor_msgs/msg/JointState',
         '/joint_torque_command': 'sensor_msgs/msg/JointState',
         '/sim/driver_status': 'ftc_interfaces/msg/DriverStatus',
         '/ftc/fault_estimate': 'ftc_interfaces/msg/FaultEstimate',
         '/ftc/controller_state': 'ftc_interfaces/msg/ControllerState',
         '/ftc/active_faults': 'ftc_interfaces/msg/ActiveFaults'}
CONTROL = qos_dict('keep_last', 1000, 'reliable', 'volatile')
LATCHED = qos_dict('keep_last', 1, 'reliable', 'transient_local')
THRESHOLDS = ((-3.0, -13.0, -9.0), (3.0, 13.0, 9.0))


def write_bag(record, path, faults=(), topics=ALL_TOPICS, resend=3, late_steps=(),
              metadata=None, law=None, close=True, chunk_interval=1e9, thresholds=THRESHOLDS,
              finished=True, namespace='/', state_every=1, trajectory=''):
    """Write `record` (a RunRecord with t = k dt from 0) as a bag at `path`; returns the writer
    (still open when `close` is False: a recorder killed after its last flush).

    faults: core FaultSpecs of /ftc/active_faults; topics: which topics to write;
    late_steps: steps whose driver status counts a late (and missed) cycle; law: the
    controller_state law (default record.law); finished: the last driver status says
    the run finished (False: a run that stopped early); state_every: /ftc/controller_state
    every that many steps and at a change of `excluded`, as the controller's state_period, naming
    `trajectory`."""
    from ftc_bag.type_registry import typestore
    store = typestore()
    T = store.types
    names = list(record.joint_names)
    n = len(names)
    dt_ns = int(round(record.dt * 1e9))
    law = law or record.law
    writer = BagWriter(path, chunk_interval=chunk_interval)
    writer.open()
    writer.add_metadata('ftc_run', run_metadata({'controller': law, 'dt': record.dt,
                                                 **(metadata or {})}))
    cids = {t: writer.add_topic(from_root(t, namespace), TYPES[t],
                                [LATCHED if t == '/ftc/active_faults' else CONTROL])
            for t in topics}

    def stamp(k):
        sec, nsec = divmod(k * dt_ns, 1_000_000_000)
        return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=sec,
                                                                                 nanosec=nsec),
                                        frame_id='')

    def put(topic, k, msg):
        if topic in cids:
            writer.write(cids[topic], k * dt_ns, store.serialize_cdr(msg, TYPES[topic]))

    def js(k, position=(), velocity=(), effort=()):
        return T['sensor_msgs/msg/JointState'](
            header=stamp(k), name=names, position=np.asarray(position, dtype=float),
            velocity=np.asarray(velocity, dtype=float), effort=np.asarray(effort, dtype=float))

    if faults:
        specs = [T['ftc_interfaces/msg/FaultSpec'](
            id=i + 1, joint=names[f.joint], kind=f.kind, profile=f.profile or '',
            amplitude=float(f.amplitude), offset=float(f.offset), frequency=float(f.frequency),
            phase=float(f.phase), rise_time=float(f.rise_time), start=float(f.start),
            duration=0.0 if math.isinf(f.duration) else float(f.duration))
            for i, f in enumerate(faults)]
        put('/ftc/active_faults', 0, T['ftc_interfaces/msg/ActiveFaults'](header=stamp(0),
                                                                             faults=specs))
    lower, upper = (np.asarray(x, dtype=float) for x in thresholds)
    zeros = np.zeros(n)
    late = 0
    detection_time = np.full(n, np.nan)
    N = record.t.size
    for k in range(N):
        applied = record.tau_applied[k - 1] if k else zeros
        sat = record.tau_applied[k - 1] + record.true_fault_torque[k - 1] if k else zeros
        if k in late_steps:
            late += 1
        detected = record.detected[k]
        newly = detected & np.isnan(detection_time)
        detection_time[newly] = record.t[k]
        first = np.flatnonzero(detected)
        for _copy in range(resend if k == 0 else 1):
            put('/sim/true_joint_states', k, js(k, record.q[k], record.dq[k], applied))
            put('/joint_states', k, js(k, record.q_meas[k], zeros, sat))
            put('/sim/driver_status', k, T['ftc_interfaces/msg/DriverStatus'](
                header=stamp(k), step=k, clock_mode='lockstep', period=0.0,
                command_latency=0.001, command_late=k in late_steps,
                command_age=-1 if k == 0 else int(k in late_steps), command_held=False,
                late_cycles=late,
                missed_cycles=late, rejected_commands=0,
                saturation_count=np.zeros(n, dtype=np.uint64),
                position_limit_hit=np.zeros(n, dtype=bool), brakes_engaged=False,
                started=k > 0, finished=finished and k == N - 1))
            put('/ftc/fault_estimate', k, T['ftc_interfaces/msg/FaultEstimate'](
                header=stamp(k), step=k, joint_names=names, phi_hat=record.phi_hat[k],
                phi_hat_filtered=record.phi_hat_filtered[k],
                torque_estimate=record.torque_estimate[k], threshold_lower=lower,
                threshold_upper=upper, detected=np.asarray(detected, dtype=bool),
                detection_time=detection_time.copy(),
                isolated_joint=int(first[0]) if first.size else -1,
                fault_class=['none'] * n if record.fault_class is None else
                [CLASSES[c] for c in record.fault_class[k]],
                classification_time=np.full(n, np.nan), classification_margin=np.full(n, np.nan),
                detection_suspended=False))
            put('/joint_torque_command', k, js(k, effort=record.tau_cmd[k]))
        put('/desired_joint_states', k, js(k, record.qd[k], record.dqd[k]))
        changed = record.excluded is not None and k and \
            (record.excluded[k] != record.excluded[k - 1]).any()
        if k % state_every and not changed:
            continue
        put('/ftc/controller_state', k, T['ftc_interfaces/msg/ControllerState'](
            header=stamp(k), step=k, joint_names=names, law=law, trajectory=trajectory,
            estimate_used=True,
            desired_position=record.qd[k], desired_velocity=record.dqd[k],
            error=record.qd[k] - record.q[k], error_rate=zeros, sync_error=zeros,
            cross_coupling_error=zeros, xi_integral=zeros, sliding_surface=zeros,
            torque=record.tau_cmd[k], torque_compensation=zeros, reconfiguration=False,
            excluded=np.zeros(n, dtype=bool) if record.excluded is None else record.excluded[k],
            reconfiguration_time=np.full(n, np.nan), reconfiguration_reason=[''] * n,
            joint_policy=['law'] * n))
    if close:
        writer.close()
    else:
        writer.flush()
    return writer
