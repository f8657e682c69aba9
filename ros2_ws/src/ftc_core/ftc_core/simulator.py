"""The offline simulator: scenario runs with the graph's components, without ROS, in batches.

`simulate_many(scenarios, laws=None, variants=None) -> [SimulationRecord | Exception]` runs many
scenarios together, over the core's batch axis (docs/architecture.md, "The batch axis"): the
runs that share a sample time, a duration, a plant model and its integration, the actuator
limits and the reconfiguration setting form one batch, (N, n) arrays of

    drive      ftc_core.drive.BatchDrive             plant = the scenario's model error, its
                                                      faults (FaultTable), encoders, end stops and
                                                      torque limits (none with actuator_limits
                                                      false), at each run's start state
    controller ftc_core.controller.BatchController   nominal model, each run's law, gains and
                                                      trajectory
    observer   ftc_core.fault_observer.BatchFaultObserver  nominal model, ESO + filter +
                                                      detection + classification (each run's
                                                      gains and eso_initial_error)

`simulate(scenario, law=None, variant=None) -> SimulationRecord` is its N = 1 case. The nodes
wrap the same classes at N = 1 (SimulatedDrive, Controller, FaultObserver; `build_components`
builds them as the nodes do), so the ROS graph reproduces a run's trajectory (to 1e-9 rad), and a
run inside a batch is the same run alone, bit for bit. Per step k, with t_k = k dt:

    sample = drive.sample()                                            # y_k, effort = sat(tau_{k-1})
    cmd    = controller.command(k, t_k, q_meas_k, dq_meas_k, phi_f_{k-1}, class_{k-1})
                                                                       # phi_f_{-1} = 0
    est    = observer.update(k, t_k, q_meas_k, sample.effort)          # estimate of step k
    drive.apply(cmd.tau)                                               # [t_k, t_{k+1}), ZOH

Row k of a record holds the true (q, dq) and q_meas at t_k, (qd, dqd) of cmd, tau_cmd = cmd.tau,
tau_applied = the torque the actuators deliver at t_k for tau_cmd (Eq. 6), true_fault_torque =
sat(tau_cmd) - tau_applied, and the estimate of step k (phi_hat, phi_hat_filtered,
torque_estimate, detected, fault_class as an index into classification.CLASSES), and excluded
= cmd.excluded (the controller's reconfiguration, with the scenario's `reconfiguration`).

A run diverges when its true state is not finite or some |e_i| = |q_d,i - q_i| exceeds the
scenario's `divergence_bound`; its record then holds the rows up to and including the step that
diverged, with `diverged = True`, `divergence_time` and `divergence_reason` (not an exception),
and the run is held at its start pose with no torque for the rest of the batch, so that it
stops contributing. What a step costs per case at N = 1 ... 1024: docs/performance.md, "The
batched core" (scripts/bench/bench_batch.py).
"""
from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ftc_core.controller import BatchController, Controller, check_gains
from ftc_core.drive import BatchDrive, SimulatedDrive
from ftc_core.dynamics import BatchDynamics, RobotDynamics
from ftc_core.encoder import BatchEncoder
from ftc_core.fault_observer import BatchFaultObserver, FaultObserver
from ftc_core.faults import FaultSet, FaultTable
from ftc_core.gains import GainPreset
from ftc_core.plant import BatchPlant
from ftc_core.robot_model import ModelError, load_robot
from ftc_core.run_config import RunConfig, build_drive, start_state
from ftc_core.run_record import RunRecord
from ftc_core.scenario import Scenario, ScenarioError, ScenarioSource, load_scenario
from ftc_core.trajectories import SineTrajectory, trajectory as make_trajectory

__all__ = ['simulate', 'simulate_many', 'batch_key', 'build_components', 'Components',
           'SimulationRecord']

# What the runs of one batch share (the scenario keys, as written; _key of the resolved
# scenario): the sample time and the number of steps, the plant model and its integration, the
# actuator limits and the reconfiguration setting.
_SHARED = ('dt', 'duration', 'substeps', 'model_error', 'actuator_limits', 'reconfiguration')


@dataclass(eq=False)
class SimulationRecord(RunRecord):
    """A RunRecord plus what the simulator knows about the run (not saved by `save`)."""

    scenario: str = ''
    variant: str | None = None
    diverged: bool = False
    divergence_time: float | None = None
    divergence_reason: str = ''
    steps_planned: int = 0
    wall_time: float = 0.0           # s of wall time of the loop
    saturation_count: tuple = ()     # per joint: periods with the command saturated
    position_limit_hit: tuple = ()   # per joint: an end stop was reached
    torque_limit: tuple = ()         # per joint: the drive's torque limit [N m] (inf: ideal)


class Components(NamedTuple):
    """The per-node components of one run, reset and ready for step 0."""

    drive: SimulatedDrive
    controller: Controller
    observer: FaultObserver
    faults: FaultSet
    scenario: Scenario
    law: str


def build_components(scenario: ScenarioSource, law: str | None = None,
                     variant: str | int | None = None) -> Components:
    """Build the drive, controller and observer of `scenario` (a Scenario, a preset name, a path
    or a mapping) for `law` (default: the scenario's first) and `variant`, the N = 1 classes as
    the nodes build them (the drive by run_config.build_drive, as the driver node)."""
    case = _prepare(scenario, law, variant)
    sc, preset = case.scenario, case.preset
    drive = build_drive(case.config, case.faults)
    ctrl = Controller(load_robot(), make_trajectory(sc.trajectory), preset, case.law, sc.dt,
                      reconfiguration=sc.reconfiguration)
    observer = FaultObserver(load_robot(), preset.eso, preset.detection, sc.dt,
                             actuator_limits=sc.actuator_limits)
    observer.reset(sc.eso_initial_error)
    return Components(drive, ctrl, observer, case.faults, sc, case.law)


def simulate(scenario: ScenarioSource, law: str | None = None,
             variant: str | int | None = None) -> SimulationRecord:
    """Run `scenario` with `law` (default: its first) and `variant` (label or index;
    None = the base scenario). Returns a SimulationRecord; a diverged run is reported in it.
    The N = 1 case of `simulate_many`."""
    (rec,) = _run_batch([_prepare(scenario, law, variant)])
    return rec


class _Case(NamedTuple):
    """One run, resolved and checked, ready to join a batch."""

    scenario: Scenario
    law: str
    config: RunConfig
    preset: GainPreset
    q0: np.ndarray
    dq0: np.ndarray | None
    faults: FaultSet


def _prepare(scenario: ScenarioSource, law: str | None, variant: str | int | None) -> _Case:
    """Resolve and check one run as build_components does (the same errors)."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    sc = scenario.resolve(variant)
    if law is None:
        law = sc.laws[0]
    if law not in sc.laws:
        raise ScenarioError(f'{sc.source}: controllers: {law!r} is not one of the laws this '
                            f'scenario compares ({", ".join(sc.laws)})')
    config = sc.run_config()
    preset = config.gain_preset()
    plant = _robot(config.model_error)
    q0, dq0 = start_state(config, plant)
    faults = FaultSet(plant.joint_names)
    for spec in sc.faults:
        faults.add(spec)
    check_gains(_robot(None), make_trajectory(sc.trajectory), preset, law, sc.dt)  # refuses
    #                                                                  an unstable loop
    return _Case(sc, law, config, preset, q0, dq0, faults)


# One robot model and one BatchDynamics (its ModelPool) per model error in a process.
_MODELS: dict[ModelError | None, tuple[RobotDynamics, BatchDynamics]] = {}


def _model(model_error: ModelError | None) -> tuple[RobotDynamics, BatchDynamics]:
    """The RobotDynamics of `model_error` (None: the nominal model) and its BatchDynamics,
    built once per process."""
    if model_error not in _MODELS:
        robot = load_robot(model_error)
        _MODELS[model_error] = robot, BatchDynamics(robot)
    return _MODELS[model_error]


def _robot(model_error: ModelError | None) -> RobotDynamics:
    return _model(model_error)[0]


def _batch_drive(cases: Sequence[_Case]) -> BatchDrive:
    """The drives of `cases` (one _key) as one BatchDrive, as run_config.build_drive builds
    each: the plant with its model error and faults, the encoders, the end stops and the torque
    limits (none with ideal actuators), reset at each run's start state."""
    c0 = cases[0]
    robot, dynamics = _model(c0.config.model_error)
    train, n, N = robot.drive_train, robot.n, len(cases)
    limits = c0.scenario.actuator_limits
    plant = BatchPlant(dynamics, FaultTable([tuple(c.faults.specs.values()) for c in cases], n),
                       c0.scenario.dt, c0.scenario.substeps,
                       robot.torque_limit if limits else np.inf)
    encoder = BatchEncoder(train.encoder_lines, train.gear_ratio, c0.scenario.dt,
                           np.array([[c.config.encoder.velocity_cutoff_hz] for c in cases]),
                           ideal=np.array([c.config.encoder.ideal for c in cases]), N=N)
    unlimited = np.full(n, np.inf)
    drive = BatchDrive(plant, encoder, robot.position_lower if limits else -unlimited,
                       robot.position_upper if limits else unlimited)
    dq0 = [np.zeros(n) if c.dq0 is None else c.dq0 for c in cases]
    drive.reset(np.array([c.q0 for c in cases]), np.array(dq0))
    return drive


def _batch_trajectory(cases: Sequence[_Case]) -> SineTrajectory:
    """The runs' desired trajectory: the preset itself when they share one, else one sine per
    run and joint ((N, n) parameters)."""
    names = {c.scenario.trajectory for c in cases}
    if len(names) == 1:
        return make_trajectory(names.pop())
    runs = [make_trajectory(c.scenario.trajectory) for c in cases]
    return SineTrajectory(*(np.array([np.broadcast_to(getattr(r, k), (r.n,)) for r in runs])
                            for k in ('amplitude', 'omega', 'phase', 'offset')))


def _batch_controller(cases: Sequence[_Case]) -> BatchController:
    robot, dynamics = _model(None)
    c0 = cases[0]
    return BatchController(robot, dynamics, _batch_trajectory(cases),
                           [c.preset for c in cases], [c.law for c in cases], c0.scenario.dt,
                           reconfiguration=c0.scenario.reconfiguration)


def _batch_observer(cases: Sequence[_Case]) -> BatchFaultObserver:
    robot, dynamics = _model(None)
    c0 = cases[0]
    obs = BatchFaultObserver(dynamics, [c.preset.eso for c in cases],
                             [c.preset.detection for c in cases], c0.scenario.dt, len(cases),
                             actuator_limits=c0.scenario.actuator_limits)
    errors = [c.scenario.eso_initial_error for c in cases]
    if any(e is not None for e in errors):
        zero = np.zeros((2, robot.n))
        obs.reset(np.stack([zero if e is None else np.asarray(e, dtype=float) for e in errors],
                           axis=1))
    else:
        obs.reset()
    return obs


def _key(case: _Case) -> tuple:
    """What the runs of one batch must share (the rest is per run)."""
    sc = case.scenario
    return (sc.dt, sc.steps, sc.substeps, case.config.model_error, sc.actuator_limits,
            sc.reconfiguration)


def simulate_many(scenarios: Sequence[ScenarioSource],
                  laws: Sequence[str | None] | None = None,
                  variants: Sequence[str | int | None] | None = None,
                  batch_size: int = 256) -> list[SimulationRecord | Exception]:
    """Run each scenario as `simulate` does, with the law and the variant of the same place in
    `laws` and `variants` (default: its first law, no variant), and return its record; in place
    of the record of a run that cannot start (a bad scenario, an unstable loop) its exception,
    so that one run never stops the others. The runs that share a dt, a duration, a plant
    model and its integration, the actuator limits and the reconfiguration setting are
    computed together, at most `batch_size` at a time (a batch's rows take about 0.3 MB per run
    and simulated second at 500 Hz until they are split into records: 256 runs of 14 s, 1.2 GB);
    each record is the one `simulate` gives for its run alone, bit for bit."""
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ValueError(f'simulate_many: batch_size must be an integer >= 1, got {batch_size!r}')
    count = len(scenarios)
    laws = [None] * count if laws is None else list(laws)
    variants = [None] * count if variants is None else list(variants)
    if not len(laws) == len(variants) == count:
        raise ValueError(f'simulate_many: {count} scenarios, {len(laws)} laws and '
                         f'{len(variants)} variants: need one of each per run')
    out: list[SimulationRecord | Exception | None] = [None] * count
    groups: dict[tuple, list[tuple[int, _Case]]] = {}
    for i, (source, law, variant) in enumerate(zip(scenarios, laws, variants)):
        try:
            case = _prepare(source, law, variant)
        except Exception as err:  # noqa: BLE001 - the run's failure is its result
            out[i] = err
            continue
        groups.setdefault(_key(case), []).append((i, case))
    for members in groups.values():
        for start in range(0, len(members), batch_size):
            chunk = members[start:start + batch_size]
            for (i, _), rec in zip(chunk, _run_batch([c for _, c in chunk])):
                out[i] = rec
    return [r for r in out if r is not None]


def _run_batch(cases: Sequence[_Case]) -> list[SimulationRecord]:
    """The closed loop of N runs of one _key, in the step order of the module docstring, as
    (N, n) arrays; a run that diverges is recorded up to that step and then held at its start
    pose with no torque, so that it stops contributing."""
    c0 = cases[0]
    sc0, N = c0.scenario, len(cases)
    drive = _batch_drive(cases)
    ctrl = _batch_controller(cases)
    obs = _batch_observer(cases)
    n, dt, steps = drive.n, sc0.dt, sc0.steps
    bound = np.array([[c.scenario.divergence_bound] for c in cases])
    ideal = drive.encoder.ideal
    q_start = np.array([c.q0 for c in cases])
    names = ('q', 'dq', 'q_meas', 'qd', 'dqd', 'tau_cmd', 'phi_hat', 'phi_hat_filtered',
             'torque_estimate', 'detected', 'fault_class', 'excluded', 'tau_applied', 'effort')
    rows: dict[str, list[np.ndarray]] = {name: [] for name in names}
    append = [rows[name].append for name in names]
    estimate_prev, class_prev = np.zeros((N, n)), None
    alive = np.ones(N, dtype=bool)
    diverged_at = np.full(N, -1)
    reasons = [''] * N
    shape = (N, n)
    start = time.perf_counter()
    with np.errstate(over='ignore', invalid='ignore'):
        for k in range(steps):
            t = k * dt
            s = drive.sample()
            cmd = ctrl.command(k, t, s.q_meas, s.dq_meas, estimate_prev, None, class_prev)
            est = obs.update(k, t, s.q_meas, s.effort, s.dq_meas)
            estimate_prev = est.phi_hat_filtered.copy()
            class_prev = est.fault_class.copy()
            qd = np.broadcast_to(cmd.qd, shape)
            for put, value in zip(append, (
                    s.q, s.dq, s.q_meas, qd, np.broadcast_to(cmd.dqd, shape), cmd.tau,
                    est.phi_hat.copy(), estimate_prev, est.torque_estimate.copy(),
                    est.detected.copy(), class_prev, cmd.excluded)):
                put(value)
            # |e_i| <= bound per run; NaN fails the comparison
            outside = ~(np.abs(qd - s.q) <= bound)
            tau = cmd.tau
            if np.count_nonzero(outside):
                for i in np.flatnonzero(outside.any(axis=1) & alive).tolist():
                    alive[i], diverged_at[i] = False, k
                    if not (np.isfinite(s.q[i]).all() and np.isfinite(s.dq[i]).all()):
                        reasons[i] = f'non-finite state at t = {t:.4f} s'
                    else:
                        error = np.max(np.abs(qd[i] - s.q[i]))
                        reasons[i] = f'|e| = {error:.3g} rad > {bound[i, 0]:g} rad at t = {t:.4f} s'
            if not alive.all():
                # a diverged run is held at its start pose with no torque
                dead = ~alive
                tau = np.where(dead[:, None], 0.0, tau)
                drive.plant.q[dead], drive.plant.dq[dead] = q_start[dead], 0.0
            drive.apply(tau)
            rows['tau_applied'].append(drive.tau_applied)
            rows['effort'].append(drive.effort)
            # A quantised encoder cannot count a non-finite position: the run ends at this step
            # (an ideal one passes it through; the next step's check finds it).
            gone = alive & ~ideal & ~drive.finite
            if np.count_nonzero(gone):
                for i in np.flatnonzero(gone).tolist():
                    alive[i], diverged_at[i] = False, k
                    reasons[i] = f'non-finite state at t = {t + dt:.4f} s'
    wall = (time.perf_counter() - start) / N
    types = {'detected': bool, 'excluded': bool, 'fault_class': int}
    stacked: dict[str, np.ndarray] = {name: np.array(rows.pop(name), dtype=types.get(name, float))
                                      for name in names}
    saturation = drive.saturation_count
    return [_record(case, i, stacked, int(diverged_at[i]), reasons[i], wall,
                    saturation[i], drive.position_limit_hit[i], drive.plant.torque_limit[i])
            for i, case in enumerate(cases)]


def _record(case: _Case, i: int, stacked: Mapping[str, np.ndarray], diverged_at: int,
            reason: str, wall: float, saturation: np.ndarray, limit_hit: np.ndarray,
            torque_limit: np.ndarray) -> SimulationRecord:
    """Run i's SimulationRecord from the batch's (steps, N, n) rows."""
    sc = case.scenario
    done = sc.steps if diverged_at < 0 else diverged_at + 1
    arrays = {name: rows[:done, i].copy() for name, rows in stacked.items()}
    if diverged_at >= 0:
        # The last row's step was not integrated: no torque was applied (NaN).
        arrays['tau_applied'][-1] = np.nan
        arrays['effort'][-1] = np.nan
    arrays['true_fault_torque'] = arrays.pop('effort') - arrays['tau_applied']
    return SimulationRecord(
        t=sc.dt * np.arange(done), joint_names=case.faults.joint_names, dt=sc.dt,
        law=case.law, fault_onset=sc.fault_onset, faults=sc.faults, scenario=sc.name,
        variant=sc.variant, diverged=diverged_at >= 0,
        divergence_time=None if diverged_at < 0 else diverged_at * sc.dt,
        divergence_reason=reason, steps_planned=sc.steps, wall_time=wall,
        saturation_count=tuple(int(c) for c in saturation),
        position_limit_hit=tuple(bool(h) for h in limit_hit),
        torque_limit=tuple(float(x) for x in torque_limit), **arrays)


def batch_key(scenario: Mapping[str, Any]) -> str:
    """The key of a scenario mapping under which `simulate_many` runs it with others: the
    scenarios with the same key can share a batch (their _SHARED keys, as written)."""
    return json.dumps({k: scenario.get(k) for k in _SHARED}, sort_keys=True, default=str)
