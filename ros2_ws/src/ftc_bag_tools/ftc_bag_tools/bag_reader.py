"""A rosbag2 MCAP bag of the graph's topics -> `ftc_core.run_record.RunRecord`, aligned by step.

`read_bag(path) -> BagRun` reads any rosbag2 bag (metadata.yaml + MCAP, ours or `ros2 bag record`'s)
by topic name and message type (ftc_bag.reading.read_raw: rosbags' `AnyReader`, message types
from the bag's own schemas, else `Stores.ROS2_JAZZY` plus the `.msg` files of the installed
`ftc_interfaces`; columns decoded in bulk by ftc_bag.decoding):

    /sim/true_joint_states   q, dq (step k); effort of step k+1 = tau_applied[k]
    /joint_states            q_meas (step k); effort of step k+1 = sat(tau_cmd[k]) as applied
    /ftc/controller_state    qd, dqd (desired_position, desired_velocity); the law(s) that ran
                             (else the `controller` of the run metadata); excluded (the joints
                             taken out of the law: reconfiguration). The controller sends it
                             every `state_period` (10 steps) and on every change of law or
                             exclusion: the steps between take qd, dqd from the trajectory
                             it names (`trajectory`; a bag of an older graph: the run
                             metadata's), and excluded from the state before them
    /desired_joint_states    qd, dqd of a bag recorded before ControllerState carried them
    /joint_torque_command    tau_cmd (effort)
    /ftc/fault_estimate      phi_hat, phi_hat_filtered, torque_estimate, detected, thresholds,
                             fault_class (the observer's classification)
    /ftc/active_faults       faults = every fault it held (by id); fault onset = the earliest
                             `start` of them
    /sim/driver_status       late and missed cycles, the last step and whether the run
                             finished (the counters of the last status: the run's verdict)

Alignment: a message belongs to step k = stamp / dt (header stamps, t_k = k dt); dt is the
run metadata's `dt`, else the smallest stamp difference of the joint states. A step published
more than once (the driver resends the state it waits on, nodes answer it again) keeps its first
copy. Row k of the record needs the joint state (true, else measured) and the desired state of
step k; with true joint states it also needs the state of step k+1, whose effort is the torque
the plant received over [t_k, t_k+1) (docs/architecture.md), so the final state the driver ends
on is not a row, exactly as in the offline simulator. true_fault_torque = sat(tau_cmd) -
tau_applied as ftc_core.run_record defines it, with sat(tau_cmd) the drive's own report
(effort of /joint_states at k+1), which is the command the drive really applied.

What a bag lacks is said, not guessed: a column whose topic is missing (or misses some of the
rows) is NaN (detected: False) and `BagRun.notes` says so in one line; `BagRun.unavailable`
names the columns, so that the analysis reports the metrics built on them as absent. A bag
without joint states (true or measured) or desired states is a `BagError`, as is a missing,
corrupt, truncated or non-bag path (one line; a bag cut short by a killed recorder can be
rebuilt with `ftc_bag_recover <bag>`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ftc_bag.decoding import decode
from ftc_bag.layout import NS_PER_S, BagError
from ftc_bag.reading import read_raw
from ftc_core.classification import CLASSES, NONE
from ftc_core.run_record import RunRecord
from ftc_core.trajectories import TRAJECTORY_PRESETS, trajectory
from ftc_ros_common import names

# The graph's topics as named at the root; a bag recorded under a namespace reads alike
# (_at_root: names.graph_namespace, names.at_root).
TRUE_STATES = names.resolve(names.TRUE_JOINT_STATES)
MEASURED_STATES = names.resolve(names.JOINT_STATES)
DESIRED_STATES = names.resolve(names.DESIRED_JOINT_STATES)
COMMAND = names.resolve(names.JOINT_TORQUE_COMMAND)
ESTIMATE = names.resolve(names.FAULT_ESTIMATE)
ACTIVE_FAULTS = names.resolve(names.ACTIVE_FAULTS)
CONTROLLER_STATE = names.resolve(names.CONTROLLER_STATE)
DRIVER_STATUS = names.resolve(names.DRIVER_STATUS)

JOINT_STATE = 'sensor_msgs/msg/JointState'
TOPIC_TYPES = {
    TRUE_STATES: JOINT_STATE,
    MEASURED_STATES: JOINT_STATE,
    DESIRED_STATES: JOINT_STATE,
    COMMAND: JOINT_STATE,
    ESTIMATE: 'ftc_interfaces/msg/FaultEstimate',
    ACTIVE_FAULTS: 'ftc_interfaces/msg/ActiveFaults',
    CONTROLLER_STATE: 'ftc_interfaces/msg/ControllerState',
    DRIVER_STATUS: 'ftc_interfaces/msg/DriverStatus',
}


@dataclass
class BagRun:
    """What one bag holds, as a RunRecord plus what the record cannot say."""
    path: Path
    record: RunRecord
    notes: list = field(default_factory=list)         # one line per missing or derived thing
    unavailable: set = field(default_factory=set)     # RunRecord columns without data
    late_cycles: int | None = None
    missed_cycles: int | None = None
    last_step: int | None = None                      # of the newest /sim/driver_status
    finished: bool | None = None                      # the driver reported the run finished
    thresholds: tuple | None = None                   # (lower, upper) (n,) N m, last estimate
    metadata: dict = field(default_factory=dict)      # the ftc_run record, decoded
    topics: dict = field(default_factory=dict)        # topic -> messages in the bag
    first_step: int = 0
    dropped_duplicates: int = 0
    read_time: float = 0.0                            # s of wall time

    @property
    def label(self):
        return self.record.law or self.path.name


def _at_root(topics):
    """The bag's topics by the name they have at the root (a bag of a graph under /arm1:
    /arm1/joint_states is /joint_states; another namespace's are not read); ValueError for a
    bag of graphs in several namespaces."""
    try:
        ns = names.graph_namespace(topics)
    except ValueError as err:
        raise ValueError(f'{err}: one graph per bag') from None
    return {topic: names.at_root(topic, ns) for topic in topics}


# ---------------------------------------------------------------------------------------------
# Topics -> step-indexed arrays

def _steps(groups, dt_ns):
    """(step per row, on-grid mask) from the header stamps of decoded rows."""
    total = sum(g.rows.size for g in groups)
    ns = np.zeros(total, dtype=np.int64)
    for g in groups:
        ns[g.rows] = (g.values['header.stamp.sec'].astype(np.int64) * NS_PER_S
                      + g.values['header.stamp.nanosec'].astype(np.int64))
    step = np.round(ns / dt_ns).astype(np.int64)
    on_grid = (np.abs(ns - step * dt_ns) <= dt_ns // 4) & (step >= 0)
    return step, on_grid


class _Topic:
    """One topic's decoded messages, first copy of each step: step -> row of `columns`."""

    def __init__(self, steps, columns):
        self.steps = steps               # sorted unique steps
        self.columns = columns           # name -> array (len(steps), ...)

    def take(self, wanted, name, fill):
        """Column `name` at the steps `wanted` ((m,) ints), `fill` where the step is absent;
        returns (values, number of absent steps)."""
        column = self.columns[name]
        idx = np.searchsorted(self.steps, wanted)
        idx_c = np.minimum(idx, max(self.steps.size - 1, 0))
        present = (idx < self.steps.size) & (self.steps[idx_c] == wanted) if self.steps.size \
            else np.zeros(wanted.size, dtype=bool)
        out = np.full((wanted.size,) + column.shape[1:], fill, dtype=column.dtype)
        out[present] = column[idx_c[present]]
        return out, int(wanted.size - present.sum())


def _index_by_step(groups, dt_ns, names_of=None, joint_names=None, columns=()):
    """Step-index decoded rows: keep on-grid rows, the first copy of each step; reorder
    per-joint columns to `joint_names` by each row's `names_of` strings. Returns
    (_Topic, duplicates dropped, off-grid rows, rows naming other joints)."""
    step, on_grid = _steps(groups, dt_ns)
    total = step.size
    keep = on_grid.copy()
    cols = {}
    for name in columns:
        sample = groups[0].values[name]
        shape = sample.shape[1:]
        if joint_names is not None and names_of is not None and sample.ndim == 2:
            shape = (len(joint_names),)
        cols[name] = np.zeros((total,) + shape, dtype=sample.dtype)
    for g in groups:
        order = None
        if names_of is not None and joint_names is not None:
            names = list(g.strings[names_of])
            if sorted(names) != sorted(joint_names) or len(names) != len(joint_names):
                keep[g.rows] = False
                continue
            order = [names.index(j) for j in joint_names]
        for name in columns:
            value = g.values[name]
            if value.ndim == 2 and joint_names is not None:
                if value.shape[1] != len(joint_names):
                    keep[g.rows] = False
                    break
                if order is not None:
                    value = value[:, order]
            if value.shape[1:] != cols[name].shape[1:]:
                keep[g.rows] = False
                break
            cols[name][g.rows] = value
    off_grid = int((~on_grid).sum())
    other = int((on_grid & ~keep).sum())
    rows = np.flatnonzero(keep)
    steps, first = np.unique(step[rows], return_index=True)   # first occurrence, bag order
    chosen = rows[first]
    return (_Topic(steps, {n: c[chosen] for n, c in cols.items()}),
            int(rows.size - chosen.size), off_grid, other)


def _dt_from(meta, state_groups, dt_hint):
    if dt_hint:
        return float(dt_hint)
    for key in ('dt', 'control_period'):
        value = meta.get(key)
        if isinstance(value, (int, float)) and value > 0:
            return float(value)
    ns = np.concatenate([g.values['header.stamp.sec'].astype(np.int64) * NS_PER_S
                         + g.values['header.stamp.nanosec'] for g in state_groups])
    diffs = np.diff(np.unique(ns))
    if diffs.size == 0:
        raise BagError('cannot tell the control period: fewer than two steps of joint states')
    return float(np.min(diffs)) / NS_PER_S


def read_bag(path, dt=None):
    """Read the bag at `path` (a rosbag2 directory or its .mcap file) into a BagRun.

    `dt` [s] overrides the control period (default: the run metadata, else the stamps).
    Raises BagError for a path that is not a readable bag, or a bag without the minimum.
    """
    start = time.perf_counter()
    path, store, connections, raws, meta, counts = read_raw(path, TOPIC_TYPES, rename=_at_root)
    notes = []
    for topic, want in TOPIC_TYPES.items():
        con = connections.get(topic)
        if con is not None and con.msgtype != want:
            notes.append(f'{topic} has type {con.msgtype}, not {want}: not used')
            raws.pop(topic, None)
    js_paths = ('header.stamp.sec', 'header.stamp.nanosec', 'position', 'velocity', 'effort')
    decoded = {t: decode(store, JOINT_STATE, raws[t], js_paths, ('name',))
               for t in (TRUE_STATES, MEASURED_STATES, COMMAND) if raws.get(t)}
    # The desired state: in ControllerState, else (a bag of an older graph) its own topic.
    controller_groups = []
    desired_topic = DESIRED_STATES
    if raws.get(CONTROLLER_STATE):
        fields = dict(store.fielddefs[TOPIC_TYPES[CONTROLLER_STATE]][1])
        carries = 'desired_position' in fields
        controller_groups = decode(
            store, TOPIC_TYPES[CONTROLLER_STATE], raws[CONTROLLER_STATE],
            ('header.stamp.sec', 'header.stamp.nanosec')
            + (('desired_position', 'desired_velocity', 'excluded') if carries else ()),
            ('joint_names', 'law') + (('trajectory',) if 'trajectory' in fields else ()))
        if carries:
            desired_topic = CONTROLLER_STATE
            decoded[CONTROLLER_STATE] = controller_groups
    if desired_topic == DESIRED_STATES and raws.get(DESIRED_STATES):
        decoded[DESIRED_STATES] = decode(store, JOINT_STATE, raws[DESIRED_STATES], js_paths,
                                         ('name',))
    state_topic = TRUE_STATES if TRUE_STATES in decoded else (
        MEASURED_STATES if MEASURED_STATES in decoded else None)
    if state_topic is None or desired_topic not in decoded:
        lacking = [t for t, ok in ((f'{TRUE_STATES} or {MEASURED_STATES}', state_topic),
                                   (f'{CONTROLLER_STATE} (or {DESIRED_STATES})',
                                    desired_topic in decoded)) if not ok]
        raise BagError(f'{path}: cannot analyse: no messages on {" and ".join(lacking)} '
                       '(joint states and desired states are the minimum)')
    dt = _dt_from(meta, decoded[state_topic], dt)
    try:
        from ftc_ros_common.stamps import period_ns
        dt_ns = period_ns(dt)
    except (ImportError, ValueError):
        dt_ns = int(round(dt * NS_PER_S))
    if dt_ns <= 0:
        raise BagError(f'{path}: control period {dt} s is not positive')
    joint_names = list(decoded[state_topic][0].strings['name'])
    if not joint_names:
        raise BagError(f'{path}: the messages of {state_topic} name no joint')
    dropped = 0

    def index(topic, groups, columns, names_of='name'):
        nonlocal dropped
        table, dups, off_grid, other = _index_by_step(groups, dt_ns, names_of, joint_names,
                                                      columns)
        dropped += dups
        if off_grid:
            notes.append(f'{topic}: {off_grid} message(s) stamped off the {dt:g} s grid ignored')
        if other:
            notes.append(f'{topic}: {other} message(s) for other joints than '
                         f'{", ".join(joint_names)} ignored')
        return table

    columns = {TRUE_STATES: ('position', 'velocity', 'effort'),
               MEASURED_STATES: ('position', 'velocity', 'effort'),
               DESIRED_STATES: ('position', 'velocity'), COMMAND: ('effort',),
               CONTROLLER_STATE: ('desired_position', 'desired_velocity', 'excluded')}
    # a command may leave its names out (the drive then takes its own order)
    tables = {t: index(t, g, columns[t], 'joint_names' if t == CONTROLLER_STATE else
                       None if t == COMMAND and not g[0].strings['name'] else 'name')
              for t, g in decoded.items()}
    states, desired = tables[state_topic], tables[desired_topic]
    if desired_topic == CONTROLLER_STATE:
        desired.columns.update(position=desired.columns['desired_position'],
                               velocity=desired.columns['desired_velocity'])
    true = tables.get(TRUE_STATES)
    measured = tables.get(MEASURED_STATES)
    # The desired state is a pure function of the trajectory and time: a step without a
    # ControllerState (sent every state_period) gets it from the recorded trajectory preset, as
    # does a step whose state the controller never took (realtime: it answers the newest state,
    # skipping older ones).
    named = next((g.strings['trajectory'] for g in controller_groups
                  if g.strings.get('trajectory')), None)
    if named is None and isinstance(meta.get('trajectory'), str):
        named = meta['trajectory']
    traj = trajectory(named) if named in TRAJECTORY_PRESETS else None
    steps = states.steps if traj is not None else np.intersect1d(states.steps, desired.steps)
    if true is not None:
        steps = steps[np.isin(steps + 1, true.steps)]
    if steps.size == 0:
        raise BagError(f'{path}: cannot analyse: no step has both {state_topic} and '
                       f'{desired_topic}' + (' (and the next true state)' if true else ''))
    first = min(states.steps[0], desired.steps[0])
    if steps[0] > first:
        lacking = [t for t, table in ((state_topic, states), (desired_topic, desired))
                   if not np.isin(first, table.steps)]
        notes.append(f'the record starts at step {steps[0]}: step(s) from {first} lack '
                     f'{" and ".join(lacking) or "the next true state"}')
    span = int(steps[-1] - steps[0] + 1)
    if span != steps.size:
        notes.append(f'{span - steps.size} step(s) between {steps[0]} and {steps[-1]} lack the '
                     'joint or desired state: not in the record'
                     + (' (the controller sends ControllerState every state_period; without a '
                        'trajectory preset named (by ControllerState or the run metadata) the '
                        'steps between have no desired state)'
                        if desired_topic == CONTROLLER_STATE and traj is None
                        else ''))
    rec = RunRecord.empty(steps.size, joint_names, dt)
    rec.t = steps * dt
    unavailable = set()

    def fill(name, table, column, at, what):
        if table is None:
            getattr(rec, name)[:] = np.nan
            unavailable.add(name)
            return False
        values, absent = table.take(at, column, np.nan)
        getattr(rec, name)[:] = values
        if absent:
            unavailable.add(name)
            notes.append(f'{what}: {absent} of {at.size} steps missing')
        return True

    if true is not None:
        fill('q', true, 'position', steps, TRUE_STATES)
        fill('dq', true, 'velocity', steps, TRUE_STATES)
        fill('tau_applied', true, 'effort', steps + 1, f'{TRUE_STATES} (effort of step k+1)')
    else:
        fill('q', measured, 'position', steps, MEASURED_STATES)
        fill('dq', measured, 'velocity', steps, MEASURED_STATES)
        rec.tau_applied[:] = np.nan
        unavailable.add('tau_applied')
        notes.append(f'no {TRUE_STATES}: tracking errors from the encoder positions of '
                     f'{MEASURED_STATES}; no true fault torque')
    if not fill('q_meas', measured, 'position', steps, MEASURED_STATES):
        notes.append(f'no {MEASURED_STATES}: no encoder positions, no saturated command, '
                     'no true fault torque')
    if traj is None:
        fill('qd', desired, 'position', steps, desired_topic)
        fill('dqd', desired, 'velocity', steps, desired_topic)
    else:
        rec.qd[:], _ = desired.take(steps, 'position', np.nan)
        rec.dqd[:], _ = desired.take(steps, 'velocity', np.nan)
        for i in np.flatnonzero(np.isnan(rec.qd).any(axis=1)):
            rec.qd[i], rec.dqd[i], _ = traj.evaluate(float(rec.t[i]))
    command = tables.get(COMMAND)
    if traj is not None and command is not None:
        skipped = int((~np.isin(steps, command.steps)).sum())
        if skipped:
            notes.append(f'{skipped} step(s) without a command (states the controller did not '
                         f'take): torque metrics over the steps it answered')
    if command is None:
        fill('tau_cmd', command, 'effort', steps, COMMAND)
        notes.append(f'no {COMMAND}: no torque metrics')
    elif traj is None:
        fill('tau_cmd', command, 'effort', steps, COMMAND)
    else:
        rec.tau_cmd[:], _ = command.take(steps, 'effort', np.nan)
    if measured is not None and true is not None:
        sat, absent = measured.take(steps + 1, 'effort', np.nan)
        rec.true_fault_torque[:] = sat - rec.tau_applied
        braked = int(np.isnan(sat).any(axis=1).sum()) - absent
        if absent:
            notes.append(f'{MEASURED_STATES} (effort of step k+1): {absent} of {steps.size} '
                         'steps missing')
            unavailable.add('true_fault_torque')
        if braked:
            notes.append(f'{braked} braked period(s) (effort NaN: the brakes, not the command, '
                         'held the joints): no true fault torque there, left out of the '
                         'estimation metrics')
    else:
        rec.true_fault_torque[:] = np.nan
        unavailable.add('true_fault_torque')

    run = BagRun(path=path, record=rec, notes=notes, unavailable=unavailable, metadata=meta,
                 topics=counts, first_step=int(steps[0]))
    _read_estimate(run, store, raws.get(ESTIMATE), dt_ns, steps, joint_names, index)
    _read_faults(run, store, raws.get(ACTIVE_FAULTS))
    _read_controller(run, controller_groups, tables.get(CONTROLLER_STATE), meta, steps)
    _read_status(run, store, raws.get(DRIVER_STATUS))
    run.dropped_duplicates = dropped
    run.read_time = time.perf_counter() - start
    return run


def _read_estimate(run, store, raws, dt_ns, steps, joint_names, index):
    rec = run.record
    names = ('phi_hat', 'phi_hat_filtered', 'torque_estimate')
    if not raws:
        for name in names:
            getattr(rec, name)[:] = np.nan
        run.unavailable.update(names + ('detected',))
        run.notes.append(f'no {ESTIMATE}: no fault estimation or detection metrics')
        return
    paths = ('header.stamp.sec', 'header.stamp.nanosec') + names + (
        'detected', 'threshold_lower', 'threshold_upper')
    groups = decode(store, TOPIC_TYPES[ESTIMATE], raws, paths, ('joint_names', 'fault_class'))
    none = CLASSES.index(NONE)
    unknown = set()
    for g in groups:     # the classes as codes (ftc_core.classification.CLASSES), per row
        names_of_row = g.strings['joint_names']
        codes = [CLASSES.index(c) if c in CLASSES else none for c in g.strings['fault_class']]
        unknown.update(c for c in g.strings['fault_class'] if c not in CLASSES)
        if len(codes) != len(names_of_row):
            codes = [none] * len(names_of_row)
        g.values['fault_class'] = np.tile(np.array(codes, dtype=np.int64), (g.rows.size, 1))
    if unknown:
        run.notes.append(f'{ESTIMATE}: unknown fault class(es) {", ".join(sorted(unknown))} '
                         'read as none')
    table = index(ESTIMATE, groups, names + ('detected', 'threshold_lower', 'threshold_upper',
                                             'fault_class'), 'joint_names')
    absent = 0
    for name in names:
        values, absent = table.take(steps, name, np.nan)
        getattr(rec, name)[:] = values
    rec.detected[:] = table.take(steps, 'detected', False)[0]
    rec.fault_class = table.take(steps, 'fault_class', none)[0]
    if absent:
        run.unavailable.update(names + ('detected',))
        run.notes.append(f'{ESTIMATE}: {absent} of {steps.size} steps missing')
    if table.steps.size:
        run.thresholds = (table.columns['threshold_lower'][-1].astype(float),
                          table.columns['threshold_upper'][-1].astype(float))


def _read_faults(run, store, raws):
    """The faults of the run: every fault any /ftc/active_faults message held (by id; one
    cleared later was still injected), as the record's `faults`, and the first onset."""
    if not raws:
        run.notes.append(f'no {ACTIVE_FAULTS}: fault onset unknown, no before/after split')
        return
    from ftc_core.faults import FaultSpecError
    from ftc_ros_common.fault_msgs import spec_from_msg
    specs = {}
    for raw in raws:          # latched: a handful of messages
        msg = store.deserialize_cdr(raw, TOPIC_TYPES[ACTIVE_FAULTS])
        for fault in msg.faults:
            if fault.id in specs:
                continue
            try:
                specs[fault.id] = spec_from_msg(fault, run.record.joint_names)
            except FaultSpecError as err:
                run.notes.append(f'{ACTIVE_FAULTS}: fault {fault.id} not read: {err}')
    if specs:
        run.record.faults = tuple(specs[i] for i in sorted(specs))
        run.record.fault_onset = min(spec.start for spec in run.record.faults)
    else:
        run.notes.append(f'{ACTIVE_FAULTS} held no fault: no before/after split')


def _read_controller(run, groups, table, meta, steps):
    """The law(s) that ran, from the decoded ControllerState rows `groups`, and the joints
    taken out of the law at each step (reconfiguration: `excluded`, from the step-indexed
    `table`, each step as the newest state at or before it says: the controller sends one on
    every change; none out before the first)."""
    if table is not None and 'excluded' in table.columns and table.steps.size:
        newest = np.searchsorted(table.steps, steps, side='right') - 1
        excluded = table.columns['excluded'][np.maximum(newest, 0)].astype(bool)
        excluded[newest < 0] = False
        run.record.excluded = excluded
    laws = []
    if groups:
        by_row = []
        for g in groups:
            step = g.values['header.stamp.sec'].astype(np.int64) * NS_PER_S \
                + g.values['header.stamp.nanosec']
            by_row += [(int(s), int(r), g.strings['law']) for s, r in zip(step, g.rows)]
        for _stamp, _row, law in sorted(by_row):
            if not laws or laws[-1] != law:
                laws.append(law)
    if laws:
        run.record.law = '->'.join(laws)
    elif meta.get('controller'):
        run.record.law = str(meta['controller'])
        run.notes.append(f'no {CONTROLLER_STATE}: controller from the run metadata')
    else:
        run.notes.append(f'no {CONTROLLER_STATE} and no run metadata: controller unknown')


def _read_status(run, store, raws):
    if not raws:
        run.notes.append(f'no {DRIVER_STATUS}: late and missed cycles unknown')
        return
    paths = ('step', 'late_cycles', 'missed_cycles', 'finished')
    groups = decode(store, TOPIC_TYPES[DRIVER_STATUS], raws, paths)
    step = np.concatenate([g.values['step'] for g in groups])
    late = np.concatenate([g.values['late_cycles'] for g in groups])
    missed = np.concatenate([g.values['missed_cycles'] for g in groups])
    finished = np.concatenate([g.values['finished'] for g in groups])
    last = int(np.argmax(step))       # counters of the newest step (they only grow)
    run.late_cycles, run.missed_cycles = int(late[last]), int(missed[last])
    run.last_step, run.finished = int(step[last]), bool(finished.any())
