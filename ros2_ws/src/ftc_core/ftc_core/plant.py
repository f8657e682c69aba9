"""The simulated FARA-AT2: the true arm of Eq. 1-2 driven through faulty actuators (Eq. 6).

`Plant.step(tau_cmd)` advances the arm over one control period [t_k, t_k + dt) with the command
held, as a drive applies it:

1. the command is saturated to the joint torque limits (motor peak torque x gear ratio) and the
   saturated joints are counted; with `torque_limits = False` (ideal actuators, the paper's
   Section 5 setting, which mentions no actuator limit) the command passes unchanged;
2. the actuator faults of Eq. 6, tau_t = (I - rho(t)) tau + f(t), are evaluated at every
   integration stage time, so time-varying faults are exact and deterministic;
3. the state is integrated with the classical fourth-order Runge-Kutta method, `substeps` steps
   per period.

Why RK4: within a period the torque is held, so the right-hand side is smooth apart from the sign
change of the Coulomb friction (Eq. 44); the open-loop arm's own time scales are far longer than
2 ms, so one RK4 step per period is accurate to about 2e-6 rad over 2 s of a stiff tracking loop
against a 64-substep reference, below half an encoder count (tests/core/test_plant.py); the
friction's sign change makes the convergence first order, so more sub-steps buy little. One step
costs four forward-dynamics calls, which keeps the offline simulator far faster than real time. An implicit method would buy nothing here: the stiff part
of the loop is the controller, which acts only at the sample instants.

Lock-in-place (docs/core_models.md): a joint whose lock fault is active at t_k is held at the
position it had when the lock began, with zero velocity; the other joints follow the constrained
dynamics M_ff ddq_f = tau_f - H_f(q, dq) with dq_l = 0. Locks are evaluated once per period.
The holding brakes of the drive (`brakes = True`, engaged by the driver's watchdog) hold every
joint the same way.

Batch axis: `BatchPlant` integrates N runs of one plant model at once. Its state q, dq and
every per-step input and output are arrays (N, n); the torque limits are (N, n) (runs with and
without actuator limits mix), the brakes (N,) bool, the faults a FaultTable of N runs. Locks
are masks (N, n): a run with a locked joint follows the constrained dynamics, the others ABA,
in the same RK4 stages. The N runs share the time t, dt and substeps; a non-finite run does not
stop the others (the drive reports it). `Plant` is the N = 1 case for one run with an editable
FaultSet, arrays (n,), the class the driver node and the simulator use.
"""
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftc_core.dynamics import BatchDynamics, RobotDynamics
from ftc_core.faults import FaultSet, FaultTable
from ftc_core.model_protocol import Vector

# Periods of fault stage values tabulated at once: the chunk's (1 + 2 substeps) x N x n gains
# and as many biases are at most 2 MB each (a FaultTable evaluation costs about the same for 1
# or 500 times, about 150 us at N = 1).
_CHUNK_VALUES = 262144
_MAX_CHUNK = 500


class BatchPlant:
    """N runs of the true arm (one `BatchDynamics`, one model) with their actuators.

    dynamics: the BatchDynamics of the plant model (shared). faults: the FaultTable of the N
    runs (assign a new one between periods to change them). dt: control period [s]; substeps:
    RK4 steps per period. torque_limit: saturation limits [N m], broadcastable to (N, n)
    (+inf: ideal actuators).
    """

    def __init__(self, dynamics: BatchDynamics, faults: FaultTable, dt: float,
                 substeps: int = 1, torque_limit: ArrayLike = np.inf) -> None:
        if not dt > 0 or int(substeps) != substeps or substeps < 1:
            raise ValueError(f'need dt > 0 and an integer substeps >= 1, got {dt}, {substeps}')
        if faults.n != dynamics.n:
            raise ValueError(f'fault table for {faults.n} joints, the plant has {dynamics.n}')
        self.dynamics, self.faults = dynamics, faults
        self.N, self.n = faults.N, dynamics.n
        self.dt, self.substeps = float(dt), int(substeps)
        shape = (self.N, self.n)
        limit = np.asarray(torque_limit, dtype=float)
        if not np.all(limit > 0):
            raise ValueError(f'torque_limit must be > 0 N m, got {limit}')
        self.torque_limit = np.array(np.broadcast_to(limit, shape))
        self._neg_limit = -self.torque_limit
        self.saturation_count = np.zeros(shape, dtype=np.int64)
        self.brakes = np.zeros(self.N, dtype=bool)
        stages = 1 + 2 * self.substeps
        self._chunk = max(1, min(_MAX_CHUNK, _CHUNK_VALUES // (stages * self.N * self.n)))
        self.reset(np.zeros(shape))

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None, t0: float = 0.0) -> None:
        """Start every run from (q0, dq0), (N, n) each, at time t0 with no lock and cleared
        counters."""
        shape = (self.N, self.n)
        self.q = np.array(np.broadcast_to(np.asarray(q0, dtype=float), shape))
        self.dq = (np.zeros(shape) if dq0 is None
                   else np.array(np.broadcast_to(np.asarray(dq0, dtype=float), shape)))
        self.t = float(t0)
        self.saturation_count[:] = 0
        self.saturated = np.zeros(shape, dtype=bool)    # clipped in the last period
        self.tau_saturated = np.zeros(shape)
        self.locked = np.zeros(shape, dtype=bool)       # held during the last period
        self._lock_position = self.q.copy()
        self._lock_rows = np.zeros(0, dtype=np.intp)    # runs with a locked joint
        self._stage_table: tuple[Any, ...] | None = None   # the chunk of stage values
        self._row = 0                                   # this period's row in the chunk

    def step(self, tau_cmd: NDArray[np.float64]) -> NDArray[np.float64]:
        """Integrate every run over [t, t + dt) with `tau_cmd` (N, n) held; returns the torque
        applied at t (N, n): after saturation and faults, the holding torque on a locked joint.

        `tau_saturated` is the saturated command held over the period, `saturated` (N, n) the
        clipped joints (NaN counts as clipped), `saturation_count` counts them.
        """
        # np.clip (Eq. 49's torque limit) as minimum and maximum, a third of its cost
        sat = np.minimum(np.maximum(tau_cmd, self._neg_limit), self.torque_limit)
        self.saturated = sat != tau_cmd           # NaN != NaN: a NaN command counts as clipped
        self.saturation_count += self.saturated
        self.tau_saturated = sat
        stages = self._stage_torques(sat)
        if self.faults.has_lock_faults or self._lock_rows.size or np.count_nonzero(self.brakes):
            self._update_locks()
        h = self.dt / self.substeps
        hh, h6 = 0.5 * h, h / 6.0
        q, dq = self.q, self.dq
        applied = stages[0]
        accel = self.dynamics.forward_dynamics
        if self._lock_rows.size:
            accel = self._accel
            applied = np.where(self.locked, self._holding_torque(applied), applied)
        tau_start = stages[0]
        for j in range(self.substeps):
            tau_mid, tau_end = stages[1 + 2 * j], stages[2 + 2 * j]
            ddq1 = accel(q, dq, tau_start)
            dq1 = dq + hh * ddq1
            ddq2 = accel(q + hh * dq, dq1, tau_mid)
            dq2 = dq + hh * ddq2
            ddq3 = accel(q + hh * dq1, dq2, tau_mid)
            dq3 = dq + h * ddq3
            ddq4 = accel(q + h * dq2, dq3, tau_end)
            q = q + h * (dq + h6 * (ddq1 + ddq2 + ddq3))
            dq = dq + h6 * (ddq1 + 2.0 * ddq2 + 2.0 * ddq3 + ddq4)
            tau_start = tau_end   # the next sub-step starts where this one ended
        if self._lock_rows.size:
            q = np.where(self.locked, self._lock_position, q)
            dq = np.where(self.locked, 0.0, dq)
        self.q, self.dq = q, dq
        # Summing sub-steps accumulates rounding; the period grid is exact.
        self.t = round((self.t + self.dt) / self.dt) * self.dt
        return applied

    def _stage_torques(self, sat: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        """Eq. 6 at the stage times of this period (start, then middle and end of each
        sub-step), from the chunk tabulated for the coming periods (re-tabulated when the fault
        table changes, the chunk is used up or the time is not the chunk's)."""
        table = self._stage_table
        if (table is None or table[0] is not self.faults or self._row >= len(table[1])
                or table[1][self._row] != self.t):
            table = self._stage_table = self._tabulate()
            self._row = 0
        row = self._row
        self._row += 1
        gain, bias, acting = table[2][row], table[3][row], table[4][row]
        return [gain[s] * sat + bias[s] if acting[s] else sat for s in range(len(acting))]

    def _tabulate(self) -> tuple[Any, ...]:
        """(faults, period start times, gain, bias, acting) for the next chunk of periods: the
        stage times are computed with the same float operations as `step` advances t."""
        starts, t = [], self.t
        for _ in range(self._chunk):
            starts.append(t)
            t = round((t + self.dt) / self.dt) * self.dt
        h = self.dt / self.substeps
        period = np.array(starts)
        times = [period]
        for _ in range(self.substeps):
            times += [period + 0.5 * h, period + h]
            period = period + h
        stage_times = np.stack(times, axis=1)                      # (K, S)
        K, S = stage_times.shape
        gain, bias, acting = self.faults.tabulate(stage_times.ravel())
        return (self.faults, starts, gain.reshape(K, S, self.N, self.n),
                bias.reshape(K, S, self.N, self.n), acting.reshape(K, S).tolist())

    def _update_locks(self) -> None:
        """The locks of this period, at t: lock faults and brakes; a joint newly locked is held
        at its present position with zero velocity."""
        locked = self.faults.locked(self.t) | self.brakes[:, None]
        newly = locked & ~self.locked
        if np.count_nonzero(newly):
            self._lock_position = np.where(newly, self.q, self._lock_position)
            self.dq = np.where(newly, 0.0, self.dq)
        self.locked = locked
        self._lock_rows = np.flatnonzero(locked.any(axis=1))

    def _accel(self, q: NDArray[np.float64], dq: NDArray[np.float64],
               tau: NDArray[np.float64]) -> NDArray[np.float64]:
        """ddq of every run while some run has a lock: ABA, the constrained dynamics for the
        runs with a lock."""
        rows = self._lock_rows
        if rows.size == self.N:
            return self._accel_locked(q, dq, tau, self.locked)
        ddq = self.dynamics.forward_dynamics(q, dq, tau)
        ddq[rows] = self._accel_locked(q[rows], dq[rows], tau[rows], self.locked[rows])
        return ddq

    def _holding_torque(self, tau: NDArray[np.float64]) -> NDArray[np.float64]:
        """Joint torques M ddq + H at t with the locks enforced, (N, n) (rows without a lock:
        `tau`); on a locked joint this is the torque actuator and lock deliver together (its
        `tau_applied`, docs/core_models.md)."""
        rows = self._lock_rows
        locked, q = self.locked[rows], self.q[rows]
        dq = np.where(locked, 0.0, self.dq[rows])
        ddq = self._accel_locked(q, dq, tau[rows], locked)
        hold = tau.copy()
        hold[rows] = self.dynamics.inverse_dynamics(q, dq, ddq)
        return hold

    def _accel_locked(self, q: NDArray[np.float64], dq: NDArray[np.float64],
                      tau: NDArray[np.float64], locked: NDArray[np.bool_]) -> NDArray[np.float64]:
        """M_ff ddq_f = tau_f - H_f(q, dq) with dq_l = 0 and ddq_l = 0, for R runs (R, n).

        M comes column by column through RNEA (M e_j, BatchDynamics.mass_times); the locked
        rows and columns are replaced by the identity and their right-hand side by 0, so one
        solve per run gives ddq_f and ddq_l = 0."""
        R, n = q.shape
        dq = np.where(locked, 0.0, dq)
        rhs = tau - self.dynamics.inverse_dynamics(q, dq, np.zeros_like(q))      # tau - H
        eye = np.eye(n)
        columns = self.dynamics.mass_times(np.repeat(q, n, axis=0), np.tile(eye, (R, 1)))
        m = columns.reshape(R, n, n)        # row j of run r: M e_j (M is symmetric)
        held = locked[:, :, None] | locked[:, None, :]
        m = np.where(held, eye, m)
        rhs = np.where(locked, 0.0, rhs)
        return np.linalg.solve(m, rhs[:, :, None])[:, :, 0]


class Plant:
    """The true arm of one run (a `RobotDynamics`, possibly with a model error) with its
    actuators: the N = 1 case of BatchPlant, arrays (n,).

    dynamics: the plant's RobotDynamics (load_robot(model_error)).
    faults: a FaultSet giving rho(t), f(t) and the locked joints (its table is read at every
    step, so faults added or removed act from the next period).
    dt: control period [s]; substeps: RK4 steps per period.
    torque_limits: True saturates the command to dynamics.torque_limit; False: ideal actuators
    (no saturation, `torque_limit` is +inf).
    """

    def __init__(self, dynamics: RobotDynamics, faults: FaultSet, dt: float, substeps: int = 1,
                 torque_limits: bool = True) -> None:
        self.dynamics = dynamics
        self.faults = faults
        self.torque_limit = (np.asarray(dynamics.torque_limit, dtype=float) if torque_limits
                             else np.full(dynamics.n, np.inf))
        self.batch = BatchPlant(BatchDynamics(dynamics), faults.table, dt, substeps,
                                self.torque_limit)
        self.dt, self.substeps = self.batch.dt, self.batch.substeps

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None, t0: float = 0.0) -> None:
        """Start from (q0, dq0) at time t0 with no lock and cleared counters."""
        n = self.dynamics.n
        self.batch.reset(np.asarray(q0, dtype=float).reshape(1, n),
                         None if dq0 is None else np.asarray(dq0, dtype=float).reshape(1, n), t0)

    @property
    def q(self) -> Vector:
        """Joint positions [rad] (n,)."""
        return self.batch.q[0]

    @property
    def dq(self) -> Vector:
        """Joint velocities [rad/s] (n,)."""
        return self.batch.dq[0]

    @property
    def t(self) -> float:
        return self.batch.t

    @property
    def saturation_count(self) -> NDArray[np.int64]:
        """Per joint, periods since reset with the command clipped (n,)."""
        return self.batch.saturation_count[0]

    @property
    def saturated(self) -> NDArray[np.bool_]:
        """Joints clipped in the last period (n,) bool."""
        return self.batch.saturated[0]

    @property
    def tau_saturated(self) -> Vector:
        """The saturated command held over the last period (n,) [N m]."""
        return self.batch.tau_saturated[0]

    @property
    def brakes(self) -> bool:
        return bool(self.batch.brakes[0])

    @brakes.setter
    def brakes(self, engaged: bool) -> None:
        self.batch.brakes[0] = bool(engaged)

    @property
    def locked(self) -> NDArray[np.bool_]:
        """Joints held by a lock-in-place fault or the brakes during the last period, (n,)."""
        return self.batch.locked[0].copy()

    def step(self, tau_cmd: ArrayLike) -> Vector:
        """Integrate over [t, t + dt) with `tau_cmd` held; returns the torque applied at t (n,).

        The returned torque is what the actuators deliver at the start of the period, after
        saturation and faults (the `effort` of the true joint state). `tau_saturated` is the
        saturated command held over the period and `saturated` (n,) flags the clipped joints.
        """
        self.batch.faults = self.faults.table
        return self.batch.step(np.asarray(tau_cmd, dtype=float).reshape(1, -1))[0]
