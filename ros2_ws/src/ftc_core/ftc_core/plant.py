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
"""
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftc_core.dynamics import RobotDynamics
from ftc_core.faults import FaultSet
from ftc_core.model_protocol import Vector


class Plant:
    """The true arm (a `RobotDynamics`, possibly with a model error) with its actuators.

    dynamics: the plant's RobotDynamics (load_robot(model_error)).
    faults: a FaultSet giving rho(t), f(t) and the locked joints.
    dt: control period [s]; substeps: RK4 steps per period.
    torque_limits: True saturates the command to dynamics.torque_limit; False: ideal actuators
    (no saturation, `torque_limit` is +inf).
    """

    def __init__(self, dynamics: RobotDynamics, faults: FaultSet, dt: float, substeps: int = 1,
                 torque_limits: bool = True) -> None:
        if not dt > 0 or int(substeps) != substeps or substeps < 1:
            raise ValueError(f'need dt > 0 and an integer substeps >= 1, got {dt}, {substeps}')
        self.dynamics = dynamics
        self.faults = faults
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.torque_limit = (np.asarray(dynamics.torque_limit, dtype=float) if torque_limits
                             else np.full(dynamics.n, np.inf))
        self._limit = self.torque_limit.tolist()
        self._neg_limit = (-self.torque_limit).tolist()
        self.saturation_count = np.zeros(dynamics.n, dtype=np.int64)
        self.tau_saturated = np.zeros(dynamics.n)
        self._none_clipped = np.zeros(dynamics.n, dtype=bool)
        self._none_clipped.setflags(write=False)
        self.brakes = False
        self.reset(np.zeros(dynamics.n))

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None, t0: float = 0.0) -> None:
        """Start from (q0, dq0) at time t0 with no lock and cleared counters."""
        n = self.dynamics.n
        self.q = np.array(q0, dtype=float).reshape(n)
        self.dq = np.zeros(n) if dq0 is None else np.array(dq0, dtype=float).reshape(n)
        self.t = float(t0)
        self.saturation_count[:] = 0
        self.saturated = self._none_clipped    # joints clipped in the last period (read-only)
        self._locked = np.zeros(n, dtype=bool)
        self._any_locked = False
        self._lock_position = self.q.copy()

    @property
    def locked(self) -> NDArray[np.bool_]:
        """Joints held by a lock-in-place fault during the last period, (n,) bool."""
        return self._locked.copy()

    def step(self, tau_cmd: ArrayLike) -> Vector:
        """Integrate over [t, t + dt) with `tau_cmd` held; returns the torque applied at t (n,).

        The returned torque is what the actuators deliver at the start of the period, after
        saturation and faults (the `effort` of the true joint state). `tau_saturated` is the
        saturated command held over the period and `saturated` (n,) flags the clipped joints.
        """
        sat = self._saturate(np.asarray(tau_cmd, dtype=float).tolist())
        tau = np.array(sat)
        self.tau_saturated = tau
        if not (self.brakes or self._any_locked or self.faults.has_lock_faults):
            return self._step_free(sat)
        self._update_locks()
        applied = self.faults.apply(tau, self.t)
        if self._locked.any():
            applied[self._locked] = self._holding_torque(tau)[self._locked]
        h = self.dt / self.substeps
        q, dq, t = self.q, self.dq, self.t
        accel = self._accel if not self._locked.any() else self._accel_locked
        for _ in range(self.substeps):
            k1v = accel(t, q, dq, tau)
            k2v = accel(t + 0.5 * h, q + 0.5 * h * dq, dq + 0.5 * h * k1v, tau)
            dq2 = dq + 0.5 * h * k2v
            k3v = accel(t + 0.5 * h, q + 0.5 * h * (dq + 0.5 * h * k1v), dq2, tau)
            dq3 = dq + h * k3v
            k4v = accel(t + h, q + h * dq2, dq3, tau)
            q = q + h * (dq + h / 6.0 * (k1v + k2v + k3v))
            dq = dq + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
            t = t + h
        if self._locked.any():
            q[self._locked] = self._lock_position[self._locked]
            dq[self._locked] = 0.0
        self.q, self.dq = q, dq
        # Summing sub-steps accumulates rounding; the period grid is exact.
        self.t = round((self.t + self.dt) / self.dt) * self.dt
        return applied

    def _saturate(self, cmd: list[float]) -> list[float]:
        """np.clip of the command list to the torque limits on Python floats, counting the
        clipped joints in `saturation_count` and flagging them in `saturated` (NaN propagates
        and counts as clipped). Within the limits, the common case, it is one comparison per
        joint."""
        lower, upper = self._neg_limit, self._limit
        if all([lo <= x <= hi for x, lo, hi in zip(cmd, lower, upper)]):
            self.saturated = self._none_clipped
            return cmd
        sat, clipped = [], []
        for x, lo, hi in zip(cmd, lower, upper):
            y = min(max(x, lo), hi) if x == x else x
            sat.append(y)
            clipped.append(y != x or x != x)
        self.saturated = np.array(clipped)
        self.saturation_count += self.saturated
        return sat

    def _update_locks(self) -> None:
        _, _, locked = self.faults.evaluate(self.t)
        locked = locked | self.brakes
        newly = locked & ~self._locked
        if newly.any():
            self._lock_position[newly] = self.q[newly]
            self.dq[newly] = 0.0
        self._locked = locked
        self._any_locked = bool(locked.any())

    def _step_free(self, tau: list[float]) -> Vector:
        """`step` without locks and brakes, for the saturated command `tau` (a list): the same
        RK4 as below, on Python floats (for n = 3 several times faster than numpy calls on
        3-element arrays; same IEEE operations in the same order, so the same numbers)."""
        fault, accel = self.faults.apply_list, self.dynamics.forward_dynamics_list
        h = self.dt / self.substeps
        hh, h6 = 0.5 * h, h / 6.0
        q, dq, t = self.q.tolist(), self.dq.tolist(), self.t
        tau_start = fault(tau, t)   # Eq. 6 at the stage times: start, middle (twice), end
        applied = np.array(tau_start)
        for _ in range(self.substeps):
            tau_mid, tau_end = fault(tau, t + hh), fault(tau, t + h)
            ddq1 = accel(q, dq, tau_start)
            dq1 = [v + hh * a for v, a in zip(dq, ddq1)]
            ddq2 = accel([x + hh * v for x, v in zip(q, dq)], dq1, tau_mid)
            dq2 = [v + hh * a for v, a in zip(dq, ddq2)]
            ddq3 = accel([x + hh * v for x, v in zip(q, dq1)], dq2, tau_mid)
            dq3 = [v + h * a for v, a in zip(dq, ddq3)]
            ddq4 = accel([x + h * v for x, v in zip(q, dq2)], dq3, tau_end)
            q = [x + h * (v + h6 * (a1 + a2 + a3))
                 for x, v, a1, a2, a3 in zip(q, dq, ddq1, ddq2, ddq3)]
            dq = [v + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                  for v, a1, a2, a3, a4 in zip(dq, ddq1, ddq2, ddq3, ddq4)]
            t, tau_start = t + h, tau_end   # the next sub-step starts where this one ended
        self.q, self.dq = np.array(q), np.array(dq)
        self.t = round((self.t + self.dt) / self.dt) * self.dt
        return applied

    def _accel(self, t: float, q: Vector, dq: Vector, tau: Vector) -> Vector:
        return self.dynamics.forward_dynamics(q, dq, self.faults.apply(tau, t))

    def _holding_torque(self, tau: Vector) -> Vector:
        """Joint torques M ddq + H at t with the locks enforced; on a locked joint this is the
        torque actuator and lock deliver together (its `tau_applied`, docs/core_models.md)."""
        dq = np.where(self._locked, 0.0, self.dq)
        ddq = self._accel_locked(self.t, self.q, dq, tau)
        return self.dynamics.inverse_dynamics(self.q, dq, ddq)

    def _accel_locked(self, t: float, q: Vector, dq: Vector, tau: Vector) -> Vector:
        free = ~self._locked
        dq = np.where(free, dq, 0.0)
        rhs = self.faults.apply(tau, t) - self.dynamics.bias(q, dq)
        m = self.dynamics.mass_matrix(q)
        ddq = np.zeros_like(dq)
        ddq[free] = np.linalg.solve(m[np.ix_(free, free)], rhs[free])
        return ddq
