"""Per-step record of one run, filled by the offline simulator and by the bag analysis.

Row k holds the values of control step k at t[k] (docs/architecture.md, step order). Torques in
N m. tau_applied is the torque the joint receives: (I - rho(t_k)) sat(tau_cmd) + f(t_k) (Eq. 6),
or for a joint held by lock_in_place the holding torque (M(q) ddq + H(q, dq))_i of the plant
(true) model in the constrained motion. The fault-torque columns share the sign of zeta in Eq. 8,
zeta = rho tau + psi - f:

    torque_estimate   = -M(q) phi_hat_filtered     (approximates rho tau + psi - f)
    true_fault_torque = sat(tau_cmd) - tau_applied  (= rho(t) sat(tau_cmd) - f(t) if not locked)

Optional (the offline simulator fills them; None where a source does not have them):
fault_class (N, n) int, the observer's classification as an index into
ftc_core.classification.CLASSES; excluded (N, n) bool, the joints the controller had taken out
of its law at step k (reconfiguration); faults, the injected faults (FaultSpec) of the run.
"""
import dataclasses
import json
import os
from collections.abc import Sequence
from typing import Any, Self
from dataclasses import dataclass, fields

import numpy as np

from ftc_core.faults import FaultSpec

# (N, n) float columns
JOINT_FIELDS = ('q', 'dq', 'q_meas', 'qd', 'dqd', 'tau_cmd', 'tau_applied', 'phi_hat',
                'phi_hat_filtered', 'torque_estimate', 'true_fault_torque')


@dataclass
class RunRecord:
    """Aligned arrays of N steps for n joints.

    t (N,) [s]; q, dq true joint state; q_meas encoder position; qd, dqd desired state;
    tau_cmd controller output; tau_applied joint torque after saturation and faults;
    phi_hat, phi_hat_filtered ESO estimate of phi (Eq. 10) and its low-pass (Eq. 54) [rad/s^2];
    torque_estimate, true_fault_torque as in the module docstring; detected (N, n) bool.
    fault_onset: start of the first fault [s] or None; dt: control period [s]; fault_class,
    excluded and faults as in the module docstring.
    """
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_meas: np.ndarray
    qd: np.ndarray
    dqd: np.ndarray
    tau_cmd: np.ndarray
    tau_applied: np.ndarray
    phi_hat: np.ndarray
    phi_hat_filtered: np.ndarray
    torque_estimate: np.ndarray
    true_fault_torque: np.ndarray
    detected: np.ndarray
    joint_names: tuple[str, ...]
    dt: float
    law: str = ''                    # the control law (control_laws.LAWS), '' if not known
    fault_onset: float | None = None
    fault_class: np.ndarray | None = None
    excluded: np.ndarray | None = None
    faults: tuple = ()

    def __post_init__(self) -> None:
        self.joint_names = tuple(self.joint_names)
        self.t = np.asarray(self.t, dtype=float)
        if self.t.ndim != 1:
            raise ValueError(f't must be 1-D, got shape {self.t.shape}')
        shape = (self.t.size, len(self.joint_names))
        for name in JOINT_FIELDS + ('detected',):
            value = np.asarray(getattr(self, name), dtype=bool if name == 'detected' else float)
            if value.shape != shape:
                raise ValueError(f'{name} must have shape {shape} (steps, joints), '
                                 f'got {value.shape}')
            setattr(self, name, value)
        for name, kind in (('fault_class', int), ('excluded', bool)):
            value = getattr(self, name)
            if value is None:
                continue
            value = np.asarray(value, dtype=kind)
            if value.shape != shape:
                raise ValueError(f'{name} must have shape {shape} (steps, joints), '
                                 f'got {value.shape}')
            setattr(self, name, value)
        self.faults = tuple(FaultSpec(**f) if isinstance(f, dict) else f for f in self.faults)
        self.dt = float(self.dt)
        self.law = str(self.law)
        self.fault_onset = None if self.fault_onset is None else float(self.fault_onset)

    @classmethod
    def empty(cls, steps: int, joint_names: Sequence[str], dt: float, law: str = '',
              fault_onset: float | None = None) -> Self:
        """A zero-filled record of `steps` rows with t = k dt, to be filled in place."""
        n = len(joint_names)
        arrays: dict[str, Any] = {name: np.zeros((steps, n)) for name in JOINT_FIELDS}
        return cls(t=dt * np.arange(steps), detected=np.zeros((steps, n), dtype=bool),
                   joint_names=tuple(joint_names), dt=dt, law=law,
                   fault_onset=fault_onset, **arrays)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write a compressed .npz (arrays plus a JSON 'meta' entry; no pickles). The law is
        saved as 'controller', the key of the files written so far."""
        meta = {'joint_names': list(self.joint_names), 'dt': self.dt,
                'controller': self.law, 'fault_onset': self.fault_onset,
                'faults': [dataclasses.asdict(f) for f in self.faults]}
        arrays = {f.name: getattr(self, f.name) for f in fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray)}
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Self:
        """Read a record written by `save`."""
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data['meta']))
            arrays = {name: data[name] for name in data.files if name != 'meta'}
        meta['law'] = meta.pop('controller', '')
        return cls(**arrays, **meta)
