"""The offline simulator: one scenario run with the graph's per-node components, without ROS.

`simulate(scenario, law=None, variant=None) -> SimulationRecord` (a RunRecord) wires the
very components the nodes wrap, in the step order of docs/architecture.md, so that the ROS graph
reproduces its trajectory (to 1e-9 rad):

    drive      ftc_core.drive.SimulatedDrive   ftc_core.run_config.build_drive of the scenario's
                                               run_config() (as the driver node builds it): plant
                                               = load_robot(model_error), encoder, end stops and
                                               torque limits (none with actuator_limits false)
    controller ftc_core.controller.Controller  nominal load_robot(), the scenario's law and gains
    observer   ftc_core.fault_observer.FaultObserver  nominal load_robot(), ESO + filter + detection
                                               (reset with the scenario's eso_initial_error)

and per step k, with t_k = k dt:

    sample = drive.sample()                                            # y_k, effort = sat(tau_{k-1})
    cmd    = controller.command(k, t_k, q_meas_k, dq_meas_k, phi_f_{k-1}, class_{k-1})
                                                                       # phi_f_{-1} = 0
    est    = observer.update(k, t_k, q_meas_k, sample.effort)          # estimate of step k
    drive.apply(cmd.tau)                                               # [t_k, t_{k+1}), ZOH

Row k of the record holds the true (q, dq) and q_meas at t_k, (qd, dqd) of cmd, tau_cmd = cmd.tau,
tau_applied = the torque the actuators deliver at t_k for tau_cmd (Eq. 6), true_fault_torque =
sat(tau_cmd) - tau_applied, and the estimate of step k (phi_hat, phi_hat_filtered,
torque_estimate, detected, fault_class as an index into classification.CLASSES), and excluded
= cmd.excluded (the controller's reconfiguration, with the scenario's `reconfiguration`).

A run diverges when the true state is not finite or some |e_i| = |q_d,i - q_i| exceeds the
scenario's `divergence_bound`; it then stops, and the record holds the rows up to and including
the step that diverged, with `diverged = True`, `divergence_time` and `divergence_reason`. It is
not an exception.

Speed: per step the work is one RK4 step of the plant (4 forward dynamics), the law's M and H,
the ESO's forward dynamics and the M of the torque estimate. The loop keeps the Python overhead
around those calls small (rows collected in lists and stacked once, no per-step copies beyond
what the components return). On the 2-core development machine a 500 Hz step takes about 95 us
(about 20x real time), a third of it in those eight Pinocchio calls and their arguments; the
rest is the components' per-joint Python arithmetic and the arrays and records their interfaces
return. See scripts/bench/bench_simulator.py for the figures.
"""
from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ftc_core.classification import CLASSES
from ftc_core.controller import Controller
from ftc_core.drive import SimulatedDrive
from ftc_core.fault_observer import FaultObserver
from ftc_core.faults import FaultSet
from ftc_core.robot_model import load_robot
from ftc_core.run_record import JOINT_FIELDS, RunRecord
from ftc_core.run_config import build_drive
from ftc_core.scenario import Scenario, ScenarioError, ScenarioSource, load_scenario
from ftc_core.trajectories import trajectory as make_trajectory

__all__ = ['simulate', 'simulate_many', 'batch_key', 'build_components', 'Components',
           'SimulationRecord']

# What the runs of one batch share (the scenario keys, as written): the sample time and the
# number of steps, the plant (its model error, integration, encoder and actuators).
_SHARED = ('dt', 'duration', 'substeps', 'model_error', 'encoder', 'actuator_limits')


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
    or a mapping) for `law` (default: the scenario's first) and `variant`."""
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    sc = scenario.resolve(variant)
    if law is None:
        law = sc.laws[0]
    if law not in sc.laws:
        raise ScenarioError(f'{sc.source}: controllers: {law!r} is not one of the laws this '
                            f'scenario compares ({", ".join(sc.laws)})')
    config = sc.run_config()               # the drive as the driver node builds it
    preset = config.gain_preset()
    drive = build_drive(config)
    faults = drive.faults
    for spec in sc.faults:
        faults.add(spec)
    traj = make_trajectory(sc.trajectory)
    ctrl = Controller(load_robot(), traj, preset, law, sc.dt,   # refuses an unstable loop
                      reconfiguration=sc.reconfiguration)
    observer = FaultObserver(load_robot(), preset.eso, preset.detection, sc.dt,
                             actuator_limits=sc.actuator_limits)
    observer.reset(sc.eso_initial_error)
    return Components(drive, ctrl, observer, faults, sc, law)


def simulate(scenario: ScenarioSource, law: str | None = None,
             variant: str | int | None = None) -> SimulationRecord:
    """Run `scenario` with `law` (default: its first) and `variant` (label or index;
    None = the base scenario). Returns a SimulationRecord; a diverged run is reported in it."""
    comp = build_components(scenario, law, variant)
    sc, drive, ctrl, obs = comp.scenario, comp.drive, comp.controller, comp.observer
    n, dt, steps, bound = drive.plant.q.size, sc.dt, sc.steps, sc.divergence_bound
    # Rows are collected in lists (an append is far cheaper than a row assignment into an array)
    # and stacked once at the end; every appended array is a fresh one from the components.
    # true_fault_torque = sat(tau_cmd) - tau_applied is taken at the end from the rows of
    # sat(tau_cmd) (the drive's effort), in one array operation.
    fields = tuple(name for name in JOINT_FIELDS if name != 'true_fault_torque') + (
        'detected', 'effort', 'fault_class', 'excluded')
    rows: dict[str, list[Any]] = {name: [] for name in fields}
    q_r, dq_r, qm_r, qd_r, dqd_r, tc_r, ta_r, ph_r, pf_r, te_r, det_r, ef_r, fc_r, ex_r = (
        rows[name].append for name in fields)
    estimate_prev, class_prev = np.zeros(n), None
    code = {kind: i for i, kind in enumerate(CLASSES)}
    diverged_at, reason = None, ''
    sample_fn, command_fn, update_fn, apply_fn = drive.sample, ctrl.command, obs.update, drive.apply
    isfinite = np.isfinite
    start = time.perf_counter()
    with np.errstate(over='ignore', invalid='ignore'):
        for k in range(steps):
            t = k * dt
            sample = sample_fn()
            q, q_meas = sample.q, sample.q_meas
            cmd = command_fn(k, t, q_meas, sample.dq_meas, estimate_prev, class_prev)
            est = update_fn(k, t, q_meas, sample.effort)
            q_r(q), dq_r(sample.dq), qm_r(q_meas), qd_r(cmd.qd), dqd_r(cmd.dqd), tc_r(cmd.tau)
            ph_r(est.phi_hat), pf_r(est.phi_hat_filtered), te_r(est.torque_estimate)
            det_r(est.detected), fc_r([code[kind] for kind in est.fault_class])
            ex_r(cmd.excluded)
            estimate_prev, class_prev = est.phi_hat_filtered, est.fault_class
            # |e_i| <= bound on Python floats; NaN fails the comparison
            if not all([abs(a - b) <= bound for a, b in zip(cmd.qd.tolist(), q.tolist())]):
                diverged_at = k
                error = np.max(np.abs(cmd.qd - q))
                reason = (f'non-finite state at t = {t:.4f} s'
                          if not (isfinite(q).all() and isfinite(sample.dq).all()) else
                          f'|e| = {error:.3g} rad > {bound:g} rad at t = {t:.4f} s')
                break
            try:
                apply_fn(cmd.tau)
            except (ValueError, OverflowError):
                # The encoder cannot count a non-finite position; anything else is a real error.
                if isfinite(drive.plant.q).all() and isfinite(drive.plant.dq).all():
                    raise
                diverged_at = k
                reason = f'non-finite state at t = {t + dt:.4f} s'
                break
            ta_r(drive.tau_applied)
            ef_r(drive.effort)
    wall = time.perf_counter() - start
    done = steps if diverged_at is None else diverged_at + 1
    if diverged_at is not None:
        # The last row's step was not integrated: no torque was applied (NaN).
        while len(rows['tau_applied']) < done:
            ta_r(np.full(n, np.nan))
            ef_r(np.full(n, np.nan))
    types = {'detected': bool, 'excluded': bool, 'fault_class': int}
    arrays: dict[str, np.ndarray] = {
        name: np.array(rows[name], dtype=types.get(name, float)).reshape(done, n)
        for name in rows}
    arrays['true_fault_torque'] = arrays.pop('effort') - arrays['tau_applied']
    return SimulationRecord(
        t=dt * np.arange(done),
        joint_names=drive.plant.dynamics.joint_names, dt=dt, law=comp.law,
        fault_onset=sc.fault_onset, faults=sc.faults, scenario=sc.name, variant=sc.variant,
        diverged=diverged_at is not None,
        divergence_time=None if diverged_at is None else diverged_at * dt,
        divergence_reason=reason, steps_planned=steps, wall_time=wall,
        saturation_count=tuple(int(c) for c in drive.saturation_count),
        position_limit_hit=tuple(bool(h) for h in drive.position_limit_hit),
        torque_limit=tuple(float(x) for x in drive.plant.torque_limit), **arrays)


def batch_key(scenario: Mapping[str, Any]) -> str:
    """The key of a scenario mapping under which `simulate_many` runs it with others: the
    scenarios with the same key can share a batch (their _SHARED keys, as written)."""
    return json.dumps({k: scenario.get(k) for k in _SHARED}, sort_keys=True, default=str)


def simulate_many(scenarios: Sequence[ScenarioSource]) -> list[SimulationRecord | Exception]:
    """Run each scenario (as `simulate` with its first law and no variant); in place of the
    record of a scenario that fails (a bad scenario, an unstable loop) its exception, so that
    one case never stops the others."""
    out: list[SimulationRecord | Exception] = []
    for sc in scenarios:
        try:
            out.append(simulate(sc))
        except Exception as err:  # noqa: BLE001 - the case's failure is its result
            out.append(err)
    return out
