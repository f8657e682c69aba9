"""Whether an injected fault is beyond its actuator's capacity (docs/core_models.md,
"Reconfiguration", "Beyond capacity").

By Eq. 6 the joint receives tau_t = (1 - rho) sat(u) + f for the command u, with sat the
torque limit tau_max of Eq. 49 and rho, f the joint's loss of effectiveness (Eq. 5) and bias
(Eq. 4, added to the actuator's torque: a positive f pushes the joint the positive way). For
rho < 1 the torques the faulty actuator can give the joint are the interval
f +- (1 - rho) tau_max. The torque the case needs is tau_n(t), what the joint received in the
same case without the fault (the fault-free run's tau_applied: same trajectory, plant, model
error and law) at the same time. The command that gives tau_n through the faulty actuator is
u = (tau_n - f) / (1 - rho), so the capacity ratio of joint i, over the samples t >= the onset
of its first fault,

    r_i = max_t |tau_n,i(t) - f_i(t)| / ((1 - rho_i(t)) tau_max,i)      (rho_i(t) >= 1: inf)

is the share of the torque limit the needed command takes at its worst, and the fault is
beyond capacity iff r_i > 1: at some time no command within the limit gives the joint the
torque its motion needs, so the joint can no longer follow, whatever the law does (the product
treats it as a failed joint; the controller's reconfiguration may take it out of the law).
For a loss of effectiveness alone that is (1 - rho) tau_max < |tau_n| at some t, for a bias
alone |tau_n - f| > tau_max: sign-aware (a bias that pushes the way the motion needs uses less
of the limit, not more), which is tighter than the sign-free bound tau_max - |f| < max |tau_n|.
A total failure is rho = 1 (inf); a lock in place is not a question of torque (the plant holds
the joint) and has no ratio (None), as a joint without a fault.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ftc_core.faults import FaultSet, FaultSpec

__all__ = ['capacity_ratio', 'beyond_capacity', 'needed_torque', 'needed_torques', 'NeededTorque',
           'FaultFreeDiverged', 'TORQUE_KINDS', 'fault_free_twin']

TORQUE_KINDS = ('bias', 'loss_of_effectiveness', 'total_failure')   # the kinds r applies to


class FaultFreeDiverged(RuntimeError):
    """The fault-free twin of a case diverged: it gives no needed torque."""


class NeededTorque(NamedTuple):
    """The torque a case needs: the fault-free run's samples t (N,) [s], the joint torque it
    received there, tau_applied (N, n) [N m], and the joints' torque limits (n,) [N m] (inf
    with ideal actuators)."""

    t: np.ndarray
    torque: np.ndarray
    torque_limit: np.ndarray


def capacity_ratio(faults: Sequence[FaultSpec], needed: NeededTorque) -> list[float | None]:
    """Per joint, the capacity ratio r_i of the module docstring for the injected `faults`
    and the `needed` torque of the same case; None for a joint with no bias, loss of
    effectiveness or total failure among `faults` (or with no sample after the onset)."""
    t = np.asarray(needed.t, dtype=float)
    tau = np.asarray(needed.torque, dtype=float)
    limit = np.asarray(needed.torque_limit, dtype=float)
    if tau.ndim != 2 or tau.shape[0] != t.size or limit.shape != (tau.shape[1],):
        raise ValueError(f'needed torque: t ({t.size},), torque {tau.shape} and torque_limit '
                         f'{limit.shape} do not agree (torque must be (len(t), n), torque_limit '
                         '(n,))')
    if not np.isfinite(tau).all() or np.any(limit <= 0) or np.isnan(limit).any():
        raise ValueError('needed torque: the torque must be finite and every torque_limit > 0 '
                         f'N m (inf: ideal actuators), got torque_limit {limit.tolist()}')
    n = limit.size
    if any(spec.joint >= n for spec in faults):
        raise ValueError(f'a fault names joint index >= {n}, the needed torque\'s joint count')
    fault_set = FaultSet([f'joint_{i + 1}' for i in range(n)])
    for spec in faults:
        fault_set.add(spec)
    ratios: list[float | None] = [None] * n
    for j in sorted({s.joint for s in faults if s.kind in TORQUE_KINDS}):
        onset = min(s.start for s in faults if s.joint == j and s.kind in TORQUE_KINDS)
        after = t >= onset
        if not after.any():
            continue
        gain, f, _ = fault_set.table.tabulate(t[after])       # Eq. 6 at every sample, (T, 1, n)
        g = gain[:, 0, j]
        with np.errstate(divide='ignore', invalid='ignore'):   # g <= 0: inf, not the quotient
            share = np.where(g <= 0.0, math.inf, np.abs(tau[after, j] - f[:, 0, j]) / (g * limit[j]))
        ratios[j] = float(share.max())
    return ratios


def beyond_capacity(ratios: Sequence[float | None]) -> list[bool | None]:
    """Per joint, whether its capacity ratio (`capacity_ratio`) is beyond capacity, r > 1;
    None where the ratio is None."""
    return [None if r is None else r > 1.0 for r in ratios]


def needed_torque(scenario: Mapping[str, Any]) -> NeededTorque:
    """The torque the scenario mapping `scenario` (a resolved one, as load_scenario takes it)
    needs: its fault-free twin (the same mapping with `faults: none`) run by the offline
    simulator. Raises FaultFreeDiverged if the twin diverges. See `needed_torques`."""
    (needed,) = needed_torques([scenario])
    if isinstance(needed, Exception):
        raise needed
    return needed


def needed_torques(scenarios: Sequence[Mapping[str, Any]]) -> list[NeededTorque | Exception]:
    """`needed_torque` of each scenario mapping, the twins not yet known run together as one
    batch of the offline simulator (`simulate_many`); a twin that diverged gives its
    FaultFreeDiverged, one that failed its exception, in place of the NeededTorque. Cached per
    process on the twin (a campaign's cases share a few: the law, the gains and the model error
    make a twin)."""
    texts = [json.dumps(fault_free_twin(sc), sort_keys=True, default=_plain) for sc in scenarios]
    todo = list(dict.fromkeys(t for t in texts if t not in _TWINS))
    if todo:
        from ftc_core.simulator import simulate_many   # the simulator imports the whole core
        for text, rec in zip(todo, simulate_many([json.loads(t) for t in todo])):
            while len(_TWINS) >= _TWINS_KEPT:
                del _TWINS[next(iter(_TWINS))]           # the oldest first
            _TWINS[text] = rec if isinstance(rec, Exception) else _needed(rec)
    return [_TWINS[t] for t in texts]


def fault_free_twin(scenario: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario mapping `scenario` without its faults, and with fixed texts (name,
    description, paper), so that the cases of one setting have one twin."""
    return dict(scenario, name='fault_free_twin', description='the fault-free twin of a case',
                paper='-', faults='none')


def _plain(value: ArrayLike) -> Any:
    return np.asarray(value).tolist()


_TWINS: dict[str, NeededTorque | Exception] = {}     # twin text -> its needed torque
_TWINS_KEPT = 256


def _needed(rec: Any) -> NeededTorque | FaultFreeDiverged:
    """The NeededTorque of a fault-free twin's SimulationRecord."""
    if rec.diverged:
        return FaultFreeDiverged(f'the fault-free twin of a case diverged '
                                 f'({rec.divergence_reason}): no needed torque')
    return NeededTorque(rec.t, rec.tau_applied, np.asarray(rec.torque_limit, dtype=float))
