"""Actuator fault models of the paper's Eq. 4-6 and the paper's fault schedules.

The actuator turns the (saturated) command tau into the joint torque (Eq. 6)

    tau_t = (I - rho(t)) tau + f(t)

with the bias fault f(t) of Eq. 4 and the loss of effectiveness rho(t) = diag(rho_i(t)) of Eq. 5.
A fault is one `FaultSpec`: a kind on one joint, a time window [start, start + duration) and,
for `bias` and `loss_of_effectiveness`, a profile giving its value inside the window:

    constant  B + A
    step      B for start <= t < start + T, then B + A
    ramp      B + A min(1, (t - start) / T)          (incipient fault, T > 0)
    sine      B + A sin(2 pi F t + P)                (absolute time t, as the paper writes faults)

with A = amplitude, B = offset, F = frequency [Hz], P = phase [rad], T = rise_time [s].
`lock_in_place` and `total_failure` have no profile. On one joint the biases add and the
effectiveness multiplies, (1 - rho_total) = prod_j (1 - rho_j); `total_failure` is rho = 1 and
`lock_in_place` is only reported (the plant holds the joint). Full definitions:
docs/core_models.md, "faults".

Batch axis: `FaultTable` compiles the fault lists of N runs into slot tables, parameters as
arrays (N, F), and evaluates them for all runs at once: the gain 1 - rho and the bias f of Eq. 6
as arrays (T, N, n) for T times, the locked joints as (N, n). `FaultSet`, the editable set of
one run (the driver node adds and removes faults by service), holds the one-run table (N = 1)
of its faults and evaluates through it, so both share one implementation.
"""
from __future__ import annotations

import dataclasses
import math
import pathlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
import yaml

from ftc_core.model_protocol import Vector
from ftc_core.validation import InputError

KINDS = ('bias', 'loss_of_effectiveness', 'lock_in_place', 'total_failure')
PROFILED_KINDS = ('bias', 'loss_of_effectiveness')
PROFILES = ('constant', 'step', 'ramp', 'sine')
# Parameters a profile reads besides amplitude and offset; the others must keep their default 0.
_PROFILE_PARAMS = {'constant': (), 'step': ('rise_time',), 'ramp': ('rise_time',),
                   'sine': ('frequency', 'phase')}
# Every parameter a profile reads (the value's A and B, then its shape).
PROFILE_PARAMETERS = {profile: ('amplitude', 'offset') + extra
                      for profile, extra in _PROFILE_PARAMS.items()}
_NUMBERS = ('start', 'duration', 'amplitude', 'offset', 'frequency', 'phase', 'rise_time')
_SHAPE_PARAMS = ('amplitude', 'offset', 'frequency', 'phase', 'rise_time')
_FIELDS = ('kind', 'joint', 'profile') + _NUMBERS

# One line per kind and profile, with units, for help texts and summaries (keys: KINDS, PROFILES).
KIND_DESCRIPTIONS = {
    'bias': 'additive torque f_i(t) (Eq. 4); amplitude and offset in N m; needs a profile',
    'loss_of_effectiveness': 'gain fault rho_i(t) (Eq. 5), dimensionless, within [-1, 1]: '
                             'rho > 0 a loss, 1 a total loss, < 0 a gain increase; '
                             'needs a profile',
    'lock_in_place': 'the joint is held at the position it had at the onset (the plant holds '
                     'it); no profile',
    'total_failure': 'rho_i = 1: the actuator gives no torque from the command; no profile',
}
PROFILE_DESCRIPTIONS = {
    'constant': 'B + A (reads amplitude A, offset B)',
    'step': 'B for start <= t < start + T, then B + A (reads A, B, rise_time T [s] >= 0)',
    'ramp': 'B + A min(1, (t - start) / T), incipient fault (reads A, B, rise_time T [s] > 0)',
    'sine': 'B + A sin(2 pi F t + P), absolute time t (reads A, B, frequency F [Hz] >= 0, '
            'phase P [rad])',
}
_VALUE_UNIT = {'bias': ' N m', 'loss_of_effectiveness': ''}
_PARAM_TEXT = {'rise_time': ('T', ' s'), 'frequency': ('F', ' Hz'), 'phase': ('P', ' rad')}

# How a compiled fault acts on its joint.
_ADD, _SCALE, _FAIL, _LOCK = range(4)
_MODE = {'bias': _ADD, 'loss_of_effectiveness': _SCALE, 'total_failure': _FAIL,
         'lock_in_place': _LOCK}


# Physical bounds of a fault (docs/core_models.md, "Physical bounds"), checked by
# `check_fault_bounds` for the injector node and the scenario loader alike.
BIAS_LIMIT_FACTOR = 3.0    # |A| + |B| of a bias <= this x the joint's peak torque [-]
MAX_FAULT_TIME = 86400.0   # s: latest start after the request, longest rise time and finite
                           # duration (one day of graph time, 43.2 million periods at 500 Hz)
MAX_PHASE = 2.0 * math.pi  # rad: |P| of a sine, one turn either way
MAX_FAULTS = 100           # faults a FaultSet holds at most (the plant evaluates every one at
                           # every RK4 stage; the paper's schedules hold 2-4)


class FaultSpecError(InputError):
    """A fault specification that cannot be accepted; the message says why."""


@dataclass(frozen=True)
class FaultSpec:
    """One actuator fault on joint index `joint` (0-based), active in [start, start + duration).

    Values are in N m for `bias` (f_i of Eq. 4) and dimensionless for `loss_of_effectiveness`
    (rho_i of Eq. 5, range [-1, 1]: rho < 0 is a gain increase, rho = 1 a total loss).
    `profile` is None (or '', the ROS message's form) for lock_in_place and total_failure.
    """
    kind: str
    joint: int
    start: float = 0.0
    duration: float = math.inf
    profile: str | None = None
    amplitude: float = 0.0
    offset: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    rise_time: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise FaultSpecError(f'unknown fault kind {self.kind!r}; '
                                 f'valid kinds: {", ".join(KINDS)}')
        if isinstance(self.joint, bool) or not isinstance(self.joint, (int, np.integer)) \
                or self.joint < 0:
            raise FaultSpecError(f'joint must be a 0-based integer index, got {self.joint!r}')
        object.__setattr__(self, 'joint', int(self.joint))
        if self.profile == '':  # the ROS message's form of "no profile"
            object.__setattr__(self, 'profile', None)
        for name in _NUMBERS:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise FaultSpecError(f'{name} must be a number, got {value!r}')
            value = float(value)
            if math.isnan(value) or (math.isinf(value) and name != 'duration'):
                raise FaultSpecError(f'{name} must be finite, got {value}')
            object.__setattr__(self, name, value)
        if self.start < 0:
            raise FaultSpecError(f'start must be >= 0 s, got {self.start}')
        if self.duration < 0:
            raise FaultSpecError(f'duration must be >= 0 s (inf = permanent), got {self.duration}')
        if self.kind in PROFILED_KINDS:
            self._check_profile()
        else:
            given = [name for name in ('profile',) + _SHAPE_PARAMS
                     if getattr(self, name) not in (None, 0.0)]
            if given:
                raise FaultSpecError(f'{self.kind} takes no profile parameters, got '
                                     f'{", ".join(given)}')

    def _check_profile(self) -> None:
        if self.profile is None:
            raise FaultSpecError(f'{self.kind} needs a profile; valid profiles: '
                                 f'{", ".join(PROFILES)}')
        if self.profile not in PROFILES:
            raise FaultSpecError(f'unknown profile {self.profile!r} for {self.kind}; '
                                 f'valid profiles: {", ".join(PROFILES)}')
        used = _PROFILE_PARAMS[self.profile]
        unused = [name for name in ('frequency', 'phase', 'rise_time')
                  if name not in used and getattr(self, name) != 0.0]
        if unused:
            raise FaultSpecError(f'profile {self.profile!r} does not use {", ".join(unused)}')
        if self.frequency < 0:
            raise FaultSpecError(f'frequency must be >= 0 Hz, got {self.frequency}')
        if self.rise_time < 0 or (self.profile == 'ramp' and self.rise_time == 0):
            raise FaultSpecError(f'rise_time must be {"> 0" if self.profile == "ramp" else ">= 0"}'
                                 f' s for profile {self.profile!r}, got {self.rise_time}')
        if self.kind == 'loss_of_effectiveness':
            low, high = self.value_range()
            if low < -1.0 or high > 1.0:
                raise FaultSpecError(f'loss_of_effectiveness must stay in [-1, 1]; profile '
                                     f'{self.profile!r} ranges over [{low:g}, {high:g}]')

    @property
    def end(self) -> float:
        """End of the window, start + duration (exclusive)."""
        return self.start + self.duration

    def state(self, t: float) -> str:
        """'scheduled' before the window, 'active' inside [start, end), 'over' after it."""
        if t < self.start:
            return 'scheduled'
        return 'active' if t < self.end else 'over'

    def starting_from(self, now: float) -> FaultSpec:
        """This fault with its window opened no earlier than `now` [s].

        A start before `now` becomes `now` and the duration is kept, so a fault requested in the
        past acts from now on for its whole duration (a ramp or step starts its rise now).
        """
        now = float(now)
        return self if self.start >= now else dataclasses.replace(self, start=now)

    def describe(self, joint_names: Sequence[str] | None = None) -> str:
        """One-line summary with units, e.g. 'bias on joint_2: sine A=60 N m, B=0 N m,
        F=0.25 Hz, P=0 rad; from 5 s until cleared'."""
        joint = joint_names[self.joint] if joint_names is not None else f'joint {self.joint + 1}'
        text = f'{self.kind} on {joint}'
        if self.profile is not None:
            unit = _VALUE_UNIT[self.kind]
            values = [f'A={self.amplitude:g}{unit}', f'B={self.offset:g}{unit}']
            values += [f'{_PARAM_TEXT[name][0]}={getattr(self, name):g}{_PARAM_TEXT[name][1]}'
                       for name in _PROFILE_PARAMS[self.profile]]
            text += f': {self.profile} {", ".join(values)}'
        if math.isinf(self.duration):
            return f'{text}; from {self.start:g} s until cleared'
        return f'{text}; from {self.start:g} s for {self.duration:g} s (until {self.end:g} s)'

    def value_range(self) -> tuple[float, float]:
        """(min, max) the profile can take inside the window (the sine's full range B -+ |A|)."""
        a, b = self.amplitude, self.offset
        if self.profile == 'sine':
            return b - abs(a), b + abs(a)
        if self.profile == 'constant':
            return b + a, b + a
        return min(b, b + a), max(b, b + a)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], joint_names: Sequence[str]) -> FaultSpec:
        """Build a spec from a scenario-file / service mapping.

        `joint` is a joint name from `joint_names` ('joint_2') or its 1-based number (2).
        Unknown keys, strings for numbers and bools are refused; absent fields take the
        defaults (duration absent = permanent).
        """
        if not isinstance(d, Mapping):
            raise FaultSpecError(f'a fault must be a mapping, got {type(d).__name__}')
        unknown = sorted(set(d) - set(_FIELDS))
        if unknown:
            raise FaultSpecError(f'unknown fault field(s) {", ".join(map(str, unknown))}; '
                                 f'valid fields: {", ".join(_FIELDS)}')
        for name in ('kind', 'joint'):
            if name not in d:
                raise FaultSpecError(f'fault field {name!r} is required')
        joint = d['joint']
        names = list(joint_names)
        if isinstance(joint, str) and joint in names:
            index = names.index(joint)
        elif isinstance(joint, int) and not isinstance(joint, bool) and 1 <= joint <= len(names):
            index = joint - 1
        else:
            raise FaultSpecError(f'unknown joint {joint!r}; valid joints: {", ".join(names)} '
                                 f'or their numbers 1..{len(names)}')
        fields = {k: v for k, v in d.items() if k != 'joint'}
        return cls(joint=index, **fields)

    def to_dict(self, joint_names: Sequence[str] | None = None) -> dict[str, Any]:
        """Inverse of `from_dict`: joint by name if `joint_names` is given, else 1-based number;
        defaulted fields are left out (no duration = permanent)."""
        d = {'kind': self.kind,
             'joint': joint_names[self.joint] if joint_names is not None else self.joint + 1,
             'start': self.start}
        if math.isfinite(self.duration):
            d['duration'] = self.duration
        if self.profile is not None:
            d['profile'] = self.profile
            for name in ('amplitude', 'offset') + _PROFILE_PARAMS[self.profile]:
                d[name] = getattr(self, name)
        return d


def check_fault_bounds(spec: FaultSpec, torque_limit: Sequence[float] | Vector, dt: float,
                      joint_names: Sequence[str] | None = None, now: float = 0.0) -> FaultSpec:
    """Refuse a `FaultSpec` that is well-formed but physically absurd; returns `spec`.

    The bounds (docs/core_models.md, "Physical bounds"), for actuators of peak torques
    `torque_limit` (n,) [N m] driven by a loop of period `dt` [s], the request made at graph
    time `now` [s]:

    - bias (f_i of Eq. 4): |A| + |B| <= BIAS_LIMIT_FACTOR * torque_limit[i], which bounds every
      value the profile takes; loss of effectiveness (rho_i of Eq. 5) stays in [-1, 1] (checked
      by FaultSpec itself);
    - a sine's frequency below the loop's Nyquist rate, F < 1 / (2 dt), and |P| <= 2 pi;
    - start - now, rise_time and a finite duration <= MAX_FAULT_TIME (duration inf = permanent).

    Raises FaultSpecError naming the field, its value and the bound.
    """
    joint = joint_names[spec.joint] if joint_names is not None else f'joint {spec.joint + 1}'
    if spec.kind == 'bias':
        limit = BIAS_LIMIT_FACTOR * float(torque_limit[spec.joint])
        size = abs(spec.amplitude) + abs(spec.offset)
        if size > limit:
            raise FaultSpecError(
                f'amplitude, offset: |A| + |B| = {size:g} N m of a bias on {joint} exceeds '
                f'{BIAS_LIMIT_FACTOR:g} x its peak torque, {limit:g} N m')
    nyquist = 0.5 / dt
    if spec.frequency >= nyquist:
        raise FaultSpecError(f'frequency: {spec.frequency:g} Hz is not below the Nyquist rate '
                             f'{nyquist:g} Hz of the {dt:g} s loop')
    if abs(spec.phase) > MAX_PHASE:
        raise FaultSpecError(f'phase: {spec.phase:g} rad is beyond one turn (|P| <= 2 pi)')
    for name, value in (('start', spec.start - now), ('rise_time', spec.rise_time),
                        ('duration', spec.duration)):
        if math.isfinite(value) and value > MAX_FAULT_TIME:
            after = ' after the request' if name == 'start' else ''
            raise FaultSpecError(f'{name}: {value:g} s{after} exceeds the maximum of '
                                 f'{MAX_FAULT_TIME:g} s' + (' (a permanent fault: inf)'
                                                            if name == 'duration' else ''))
    return spec


_CONSTANT, _STEP, _RAMP, _SINE = range(4)
_PROFILE_CODE = {'constant': _CONSTANT, 'step': _STEP, 'ramp': _RAMP, 'sine': _SINE}


class FaultTable:
    """The faults of N runs compiled into slot tables and evaluated for all runs at once.

    Batch axis: `runs` is a sequence of N fault lists (one per run, in a FaultSet's order); slot
    f of run i holds the f-th fault of run i, and every parameter is an array of shape (N, F)
    (F = the longest list; the empty slots of shorter lists never act). Evaluated at the times t
    (T,), `tabulate` gives the gain 1 - rho and the bias f of Eq. 4-6 as arrays (T, N, n), so
    that Eq. 6 for every run, joint and stage time is one multiply-add,

        tau_t = gain * tau + f,     gain = prod_j (1 - rho_j), 0 under a total failure,

    with the slots applied in order per joint as FaultSet defines it: the biases add, the
    losses of effectiveness multiply and a total failure zeroes the gain. `locked` gives the
    joints held by a lock_in_place fault (N, n). A FaultSet holds the one-run table (N = 1) of
    its faults; the batched plant tabulates the stage times of a chunk of steps at once.
    """

    def __init__(self, runs: Sequence[Sequence[FaultSpec]], n: int) -> None:
        runs = [tuple(specs) for specs in runs]
        if not runs:
            raise FaultSpecError('a fault table needs at least one run (N >= 1)')
        self.N, self.n = len(runs), int(n)
        self.F = F = max(len(specs) for specs in runs)
        shape = (self.N, F)
        self.start, self.end = np.zeros(shape), np.zeros(shape)   # empty slots: [0, 0)
        self.amplitude, self.offset = np.zeros(shape), np.zeros(shape)
        self.omega, self.phase, self.rise_time = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.mode = np.full(shape, -1)
        self.profile = np.full(shape, -1)
        self.joint_mask = np.zeros((self.N, F, self.n), dtype=bool)
        for i, specs in enumerate(runs):
            for f, spec in enumerate(specs):
                if not isinstance(spec, FaultSpec):
                    raise FaultSpecError(f'run {i}, fault {f}: expected a FaultSpec, got '
                                         f'{type(spec).__name__}')
                if spec.joint >= self.n:
                    raise FaultSpecError(f'run {i}, fault {f}: joint index {spec.joint} is not '
                                         f'below the {self.n} joints')
                self.start[i, f], self.end[i, f] = spec.start, spec.end
                self.amplitude[i, f], self.offset[i, f] = spec.amplitude, spec.offset
                self.omega[i, f] = 2.0 * math.pi * spec.frequency
                self.phase[i, f], self.rise_time[i, f] = spec.phase, spec.rise_time
                self.mode[i, f] = _MODE[spec.kind]
                self.profile[i, f] = _PROFILE_CODE.get(spec.profile or '', -1)
                self.joint_mask[i, f, spec.joint] = True
        # the switch of a step and the end of a ramp's rise, and the ramp's rate (as FaultSpec
        # computes them: start + T, A / T)
        self._switch = self.start + self.rise_time
        ramp = self.profile == _RAMP
        self._rate = np.divide(self.amplitude, self.rise_time, out=np.zeros(shape), where=ramp)
        self._lock = self.mode == _LOCK
        self.has_lock_faults = bool(np.count_nonzero(self._lock))
        # per slot: the runs' modes and profiles present (only those are computed)
        self._slot_modes = [sorted(set(self.mode[:, f].tolist()) - {-1, _LOCK}) for f in range(F)]
        self._slot_profiles = [sorted(set(self.profile[:, f].tolist()) - {-1}) for f in range(F)]

    def _values(self, f: int, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """The profile value of slot f at the times t (T, 1): (T, N)."""
        a, b = self.amplitude[:, f], self.offset[:, f]
        value = np.zeros((t.shape[0], self.N))
        for code in self._slot_profiles[f]:
            if code == _CONSTANT:
                v = np.broadcast_to(a + b, value.shape)
            elif code == _STEP:
                v = np.where(t < self._switch[:, f], b, b + a)
            elif code == _RAMP:
                v = np.where(t < self._switch[:, f],
                             b + self._rate[:, f] * (t - self.start[:, f]), b + a)
            else:
                v = b + a * np.sin(self.omega[:, f] * t + self.phase[:, f])
            value = np.where(self.profile[:, f] == code, v, value)
        return value

    def tabulate(self, times: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                  NDArray[np.bool_]]:
        """(gain, f, acting) of Eq. 6 at the times `times` (T,) [s]: the gain 1 - rho_total and
        the bias f [N m], (T, N, n) each, and acting (T,) bool, True where a bias, loss or total
        failure of some run acts (elsewhere gain = 1 and f = 0)."""
        t = np.asarray(times, dtype=float).reshape(-1, 1)            # (T, 1)
        gain = np.ones((t.shape[0], self.N, self.n))
        bias = np.zeros((t.shape[0], self.N, self.n))
        acting = np.zeros(t.shape[0], dtype=bool)
        for f in range(self.F):
            inside = (self.start[:, f] <= t) & (t < self.end[:, f]) & ~self._lock[:, f]  # (T, N)
            if not np.count_nonzero(inside):
                continue
            acting |= inside.any(axis=1)
            on = inside[:, :, None] & self.joint_mask[None, :, f, :]                   # (T, N, n)
            value = self._values(f, t)[:, :, None]
            mode = self.mode[None, :, f, None]
            for code in self._slot_modes[f]:
                where = on & (mode == code)
                if code == _ADD:
                    bias = np.where(where, bias + value, bias)
                elif code == _SCALE:
                    gain = np.where(where, gain * (1.0 - value), gain)
                else:
                    gain = np.where(where, 0.0, gain)
        return gain, bias, acting

    def locked(self, t: float) -> NDArray[np.bool_]:
        """Joints held by an active lock_in_place fault at time t [s], (N, n) bool."""
        if not self.has_lock_faults:
            return np.zeros((self.N, self.n), dtype=bool)
        on = (self.start <= t) & (t < self.end) & self._lock                       # (N, F)
        return (on[:, :, None] & self.joint_mask).any(axis=1)


class FaultSet:
    """The faults acting on the n actuators of one run, several at once and several per joint.

    Every change compiles a new immutable one-run FaultTable (`table`), so the plant, which
    reads the table at every period, sees either the old or the new set, never half of one.
    """

    def __init__(self, joint_names: Sequence[str]) -> None:
        self.joint_names = tuple(joint_names)
        self.n = len(self.joint_names)
        self._specs: dict[int, FaultSpec] = {}
        self._next_id = 1  # ids start at 1: 0 means "no id" in ftc_interfaces/InjectFault
        self._compile()

    def _compile(self) -> None:
        self.table = FaultTable([tuple(self._specs.values())], self.n)

    @property
    def has_lock_faults(self) -> bool:
        """True if some fault of the set (active or not) is a lock_in_place."""
        return self.table.has_lock_faults

    def add(self, spec: FaultSpec) -> int:
        """Add a validated `FaultSpec`; returns its integer id (1, 2, ...; never reused).
        A refused spec (unknown joint, MAX_FAULTS held already) changes nothing."""
        if not isinstance(spec, FaultSpec):
            raise FaultSpecError(f'expected a FaultSpec, got {type(spec).__name__}')
        if spec.joint >= self.n:
            valid = ', '.join(f'{i} ({name})' for i, name in enumerate(self.joint_names))
            raise FaultSpecError(f'unknown joint index {spec.joint}; valid joints: {valid}')
        if len(self._specs) >= MAX_FAULTS:
            raise FaultSpecError(f'the set already holds {len(self._specs)} faults, the maximum; '
                                 'clear some first')
        fault_id = self._next_id
        self._next_id += 1
        self._specs[fault_id] = spec
        self._compile()
        return fault_id

    def remove(self, fault_id: int) -> None:
        """Remove the fault with id `fault_id` (KeyError if there is none)."""
        if fault_id not in self._specs:
            raise KeyError(f'no fault with id {fault_id}; ids: {sorted(self._specs)}')
        del self._specs[fault_id]
        self._compile()

    def clear(self) -> None:
        """Remove all faults (ids are not reused)."""
        self._specs = {}
        self._compile()

    @property
    def specs(self) -> dict[int, FaultSpec]:
        """{id: FaultSpec} of all faults, active or not."""
        return dict(self._specs)

    def active(self, t: float) -> dict[int, FaultSpec]:
        """{id: FaultSpec} of the faults whose window contains t."""
        return {i: s for i, s in self._specs.items() if s.start <= t < s.end}

    @property
    def onset(self) -> float | None:
        """Start of the earliest fault [s], or None without faults."""
        return min((s.start for s in self._specs.values()), default=None)

    def evaluate(self, t: float) -> tuple[Vector, Vector, NDArray[np.bool_]]:
        """(rho, f, locked) at time t: rho_total (n,), bias f (n,) [N m], locked (n,) bool."""
        gain, bias, _ = self.table.tabulate((t,))
        return 1.0 - gain[0, 0], bias[0, 0], self.table.locked(t)[0]

    def apply(self, tau: ArrayLike, t: float) -> Vector:
        """Eq. 6: the torque (I - rho(t)) tau + f(t) the actuators give for the command tau (n,)."""
        gain, bias, _ = self.table.tabulate((t,))
        return gain[0, 0] * np.asarray(tau, dtype=float) + bias[0, 0]


# The paper's fault schedules. Simulation faults (Sec. 5) act for t > 5 s; experiment faults
# (Sec. 6.3) are written in the 500 Hz sample index k and act for k > 5000, i.e. t > 10 s,
# with sin(pi k / 2400) = sin(2 pi F t) for F = 500 / 4800 Hz.
_SAMPLE_RATE = 500.0
_SIM_START = 5.0
_EXP_START = 5000 / _SAMPLE_RATE
_EXP_F = _SAMPLE_RATE / 4800.0


def _rho2_sim() -> FaultSpec:
    return FaultSpec('loss_of_effectiveness', 1, _SIM_START, profile='sine', amplitude=0.4,
                     frequency=0.5)


def _f2_sim() -> FaultSpec:
    return FaultSpec('bias', 1, _SIM_START, profile='sine', amplitude=60.0, frequency=0.25)


def _eq51(rho: float) -> list[FaultSpec]:
    return [_f2_sim(), FaultSpec('loss_of_effectiveness', 1, _SIM_START, profile='constant',
                                 amplitude=rho)]


def _eq55() -> list[FaultSpec]:
    return [FaultSpec('loss_of_effectiveness', 1, _EXP_START, profile='sine', amplitude=0.4,
                      frequency=_EXP_F),
            FaultSpec('bias', 1, _EXP_START, profile='sine', amplitude=-60.0, frequency=_EXP_F)]


_PRESETS = {
    'eq45': lambda: [_rho2_sim(), _f2_sim()],
    'eq50': lambda: [_rho2_sim(), _f2_sim()],
    'eq51_c1': lambda: _eq51(0.1),
    'eq51_c2': lambda: _eq51(0.5),
    'eq51_c3': lambda: _eq51(0.9),
    'eq52': lambda: [FaultSpec('bias', 0, _SIM_START, profile='constant', amplitude=60.0),
                     _rho2_sim(), _f2_sim(),
                     FaultSpec('loss_of_effectiveness', 2, _SIM_START, profile='sine',
                               amplitude=0.7, frequency=0.5)],
    'eq55': _eq55,
    'eq56': lambda: [FaultSpec('bias', 0, _EXP_START, profile='constant', amplitude=30.0),
                     *_eq55(),
                     FaultSpec('loss_of_effectiveness', 2, _EXP_START, profile='constant',
                               amplitude=-0.7)],
}
PAPER_FAULT_PRESETS = tuple(_PRESETS)


def paper_faults(name: str) -> list[FaultSpec]:
    """The paper's fault schedule `name` (one of PAPER_FAULT_PRESETS) as a list of FaultSpec."""
    if name not in _PRESETS:
        raise KeyError(f'unknown fault preset {name!r}; valid: {", ".join(PAPER_FAULT_PRESETS)}')
    return _PRESETS[name]()


def load_fault_schedule(source: str | pathlib.PurePath,
                        joint_names: Sequence[str]) -> list[FaultSpec]:
    """The faults of a schedule as a list of FaultSpec: '' (none), a name of
    PAPER_FAULT_PRESETS, or the path of a YAML file holding a list of fault mappings in the
    `FaultSpec.from_dict` form (joint by name or 1-based number).

    Raises FaultSpecError naming the problem (unknown preset and no such file, unreadable or
    malformed YAML, not a list, the index and reason of an invalid fault).
    """
    if not isinstance(source, str):
        raise FaultSpecError(f'a fault schedule must be a preset name or a path, got {source!r}')
    if source == '':
        return []
    if source in _PRESETS:
        specs = paper_faults(source)
        n = len(tuple(joint_names))
        if any(spec.joint >= n for spec in specs):
            raise FaultSpecError(f'fault preset {source!r} needs more than {n} joints')
        return specs
    path = pathlib.Path(source)
    if not path.is_file():
        raise FaultSpecError(f'fault schedule {source!r} is neither a preset '
                             f'({", ".join(PAPER_FAULT_PRESETS)}) nor a file')
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise FaultSpecError(f'fault schedule {source}: cannot be read: {reason}') from None
    if not isinstance(data, list):
        raise FaultSpecError(f'fault schedule {source}: expected a YAML list of fault mappings, '
                             f'got {type(data).__name__}')
    specs = []
    for number, item in enumerate(data, start=1):
        try:
            specs.append(FaultSpec.from_dict(item, joint_names))
        except FaultSpecError as err:
            raise FaultSpecError(f'fault schedule {source}: fault {number}: {err}') from None
    return specs
