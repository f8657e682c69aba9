"""Gain sets, the presets of presets/gains.yaml and their validation.

Static checks (on creation): the ESO polynomial s^3 + a1 s^2 + a2 s + a3 is Hurwitz (Routh: all
a_i > 0 and a1 a2 > a3, Eq. 10), 0 < eps < 1 (Eq. 10), 0 < v <= 1 (Eq. 54), controller gains
finite, of length n and of the right sign, and Theorem 2's k3 > kappa for AFTC-SSMC.

Dynamic check (closed_loop_stability / validate_closed_loop): the sampled closed loop linearised
at a set of mass matrices M(q) (e.g. a grid over the joint range and the trajectory's start):
exact model cancellation, sat (Eq. 49) in its linear region (effective gain k2 + k1/lam), the
plant a double integrator per joint driven through M^-1 by a zero-order hold over dt, the ESO of
eso.py, the Eq. 54 filter and the one-step delay of the estimate (docs/architecture.md), an
optional first-order velocity-measurement filter dq_f,k = p dq_f,k-1 + (1 - p) dq_k (p = 0: none)
and the SSMC xi-integral state. The loop matrix is obtained by running the real observer, filter
and law classes once per state direction on a linear model, so it is exactly what they compute.
"""

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, Self

import numpy as np
from numpy.typing import ArrayLike
import yaml

from ftc_core.control_laws import LAWS, SlidingModeLaw
from ftc_core.detection import DEFAULT_PERSISTENCE
from ftc_core.eso import ExtendedStateObserver, LowPassFilter
from ftc_core.model_protocol import Matrix, RobotModel, Vector
from ftc_core.validation import InputError, per_joint, require_per_joint

PRESETS_FILE = Path(__file__).parent / 'presets' / 'gains.yaml'


class GainError(InputError):
    """A gain set violates a condition; the message names where, the joint and the condition."""


@dataclass(frozen=True)
class EsoGains:
    """ESO (Eq. 10) and filter (Eq. 54) parameters; eps is one value per joint."""

    alpha: tuple[float, ...]
    eps: tuple[float, ...]
    v: float

    @classmethod
    def create(cls, n: int, alpha: Sequence[float], eps: ArrayLike, v: ArrayLike,
               where: str = 'eso') -> Self:
        if np.ndim(alpha) != 1 or len(alpha) != 3:
            raise GainError(f'{where}.alpha = {alpha!r}: need three coefficients (a1, a2, a3)')
        a = per_joint(alpha, 3, f'{where}.alpha', GainError)
        if not (min(a) > 0 and a[0] * a[1] > a[2]):
            raise GainError(f'{where}.alpha = {a}: s^3 + a1 s^2 + a2 s + a3 is not Hurwitz '
                            '(Routh: need a1, a2, a3 > 0 and a1 a2 > a3)')
        e = per_joint(eps, n, f'{where}.eps', GainError)
        require_per_joint(e, lambda x: (x > 0) & (x < 1), f'{where}.eps', '0 < eps < 1',
                          GainError)
        vv = per_joint(v, 1, f'{where}.v', GainError)[0]
        if not 0 < vv <= 1:
            raise GainError(f'{where}.v = {vv}: violates 0 < v <= 1')
        return cls(a, e, vv)


@dataclass(frozen=True)
class ControllerGains:
    """Per-joint diagonal gains of one law (Eq. 24-25, 46-49), each a tuple of n floats."""

    law: str
    c: tuple[float, ...]
    alpha: tuple[float, ...]
    kappa: tuple[float, ...]
    k1: tuple[float, ...]
    k2: tuple[float, ...]
    k3: tuple[float, ...]
    lam: tuple[float, ...]
    psi: tuple[float, ...]
    gamma: tuple[float, ...]

    @classmethod
    def create(cls, n: int, law: str, c: ArrayLike, k1: ArrayLike, k2: ArrayLike, lam: ArrayLike,
               alpha: ArrayLike = 0.0, kappa: ArrayLike = 0.0, k3: ArrayLike = 0.0,
               psi: ArrayLike = 1.0, gamma: ArrayLike = 1.0, where: str | None = None) -> Self:
        where = where or law
        if law not in LAWS:
            raise GainError(f'{where}: unknown law {law!r}, expected one of {LAWS}')
        raw = dict(c=c, alpha=alpha, kappa=kappa, k1=k1, k2=k2, k3=k3, lam=lam, psi=psi, gamma=gamma)
        v = {k: per_joint(x, n, f'{where}.{k}', GainError) for k, x in raw.items()}
        for k in ('c', 'lam', 'psi', 'gamma'):
            require_per_joint(v[k], lambda x: x > 0, f'{where}.{k}', f'{k} > 0', GainError)
        for k in ('k1', 'k2', 'alpha', 'kappa', 'k3'):
            require_per_joint(v[k], lambda x: x >= 0, f'{where}.{k}', f'{k} >= 0', GainError)
        if law == 'aftc_ssmc':
            require_per_joint(v['k3'], lambda x: x > np.asarray(v['kappa']), f'{where}.k3',
                              f'Theorem 2: k3 > kappa (kappa = {v["kappa"]})', GainError)
        else:
            for k in ('alpha', 'kappa', 'k3'):
                require_per_joint(v[k], lambda x: x == 0, f'{where}.{k}',
                                  f'{k} = 0 ({k} is not used by {law})', GainError)
        return cls(law, **v)


@dataclass(frozen=True)
class DetectionSettings:
    """Per-joint band [lower, upper] on the torque estimate [N m] and the persistence [samples]
    of the fault detection for monitoring (Figs. 10, 13; detection.py)."""

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    persistence: int

    @classmethod
    def create(cls, n: int, lower: ArrayLike, upper: ArrayLike,
               persistence: int = DEFAULT_PERSISTENCE, where: str = 'detection') -> Self:
        lo = per_joint(lower, n, f'{where}.lower', GainError)
        hi = per_joint(upper, n, f'{where}.upper', GainError)
        require_per_joint(hi, lambda x: x > np.asarray(lo), f'{where}.upper',
                          f'upper > lower ({lo})', GainError)
        if isinstance(persistence, bool) or int(persistence) != persistence or persistence < 1:
            raise GainError(f'{where}.persistence = {persistence!r}: need an integer >= 1')
        return cls(lo, hi, int(persistence))


@dataclass(frozen=True)
class GainPreset:
    name: str
    eso: EsoGains
    detection: DetectionSettings
    controllers: MappingProxyType[str, ControllerGains]  # law -> ControllerGains


# Presets loaded, by (name, n, file, its modification time and size): a campaign's cases read
# the same preset thousands of times, and parsing the file costs about 0.1 s. GainPresets are
# immutable, so one object serves every caller; an edited file is read again.
_LOADED: dict[tuple, GainPreset] = {}


def load_preset(name: str, n: int = 3, path: str | os.PathLike[str] = PRESETS_FILE) -> GainPreset:
    """Load and statically validate preset `name` from the YAML file (schema at its top)."""
    try:
        info = os.stat(path)
    except OSError as err:
        raise GainError(f'cannot read the presets file {path}: {err.strerror}') from None
    key = (name, n, os.path.realpath(path), info.st_mtime_ns, info.st_size)
    if key not in _LOADED:
        _LOADED[key] = _load_preset(name, n, path)
    return _LOADED[key]


def _load_preset(name: str, n: int, path: str | os.PathLike[str]) -> GainPreset:
    try:
        with open(path, encoding='utf-8') as fh:
            presets = yaml.safe_load(fh)
    except OSError as err:
        raise GainError(f'cannot read the presets file {path}: {err.strerror}') from None
    except yaml.YAMLError as err:
        raise GainError(f'presets file {path} is not valid YAML: {err}') from None
    if not isinstance(presets, dict):
        raise GainError(f'presets file {path} must map preset names to presets')
    if name not in presets:
        raise GainError(f'no preset {name!r} in {path}; have {sorted(presets)}')
    entry = presets[name]
    missing = [key for key in ('eso', 'detection', 'controllers') if key not in entry]
    if missing:
        raise GainError(f'{name}: missing section(s) {", ".join(missing)} in {path}')
    try:
        eso = EsoGains.create(n, where=f'{name}.eso', **entry['eso'])
        detection = DetectionSettings.create(n, where=f'{name}.detection', **entry['detection'])
        laws = {law: ControllerGains.create(n, law, where=f'{name}.controllers.{law}', **g)
                for law, g in entry['controllers'].items()}
    except TypeError as err:  # missing or unknown field
        raise GainError(f'{name}: {err}') from None
    return GainPreset(name, eso, detection, MappingProxyType(laws))


def with_overrides(preset: GainPreset, eso: Mapping[str, Any] | None = None,
                   detection: Mapping[str, Any] | None = None, where: str = '') -> GainPreset:
    """`preset` with some ESO (alpha, eps, v) and detection (lower, upper, persistence) values
    replaced, validated as a whole (GainError naming `where`eso.<key> or detection.<key>): the
    one merge of the scenario files' `eso` and of the observer's and controller's parameters."""
    if not eso and not detection:
        return preset
    n = len(preset.eso.eps)
    changes: dict[str, Any] = {}
    if eso:
        values = {'alpha': preset.eso.alpha, 'eps': preset.eso.eps, 'v': preset.eso.v, **eso}
        changes['eso'] = EsoGains.create(n, where=f'{where}eso', **values)
    if detection:
        values = {'lower': preset.detection.lower, 'upper': preset.detection.upper,
                  'persistence': preset.detection.persistence, **detection}
        changes['detection'] = DetectionSettings.create(n, where=f'{where}detection', **values)
    return replace(preset, **changes)


class _LinearModel:
    """Constant M, H = 0: the loop after exact model cancellation, linearised at one M(q)."""

    def __init__(self, m: ArrayLike) -> None:
        self.m = np.asarray(m, dtype=float)
        self.n = self.m.shape[0]
        self.m_inv = np.linalg.inv(self.m)

    def mass_matrix(self, q: Vector) -> Matrix:
        return self.m

    def bias(self, q: Vector, dq: Vector) -> Vector:
        return np.zeros(self.n)

    def forward_dynamics(self, q: Vector, dq: Vector, tau: Vector) -> Vector:
        return self.m_inv @ tau


_BLOCKS = ('q', 'dq', 'dq_f', 'x1_hat', 'x2_hat', 'phi_hat', 'q_prev', 'tau_prev', 'phi_f', 'xi_int')


def closed_loop_matrix(eso_gains: EsoGains, ctrl_gains: ControllerGains, m: ArrayLike,
                       dt: float, velocity_pole: float = 0.0) -> Matrix:
    """Transition matrix of the sampled loop at mass matrix m (state blocks as in _BLOCKS)."""
    model = _LinearModel(m)
    n = model.n
    eso = ExtendedStateObserver(eso_gains.alpha, eso_gains.eps, dt, n)
    filt = LowPassFilter(eso_gains.v, n)
    law = SlidingModeLaw(ctrl_gains, dt, n)
    zero = np.zeros(n)
    # scale so that |s| stays far inside the linear region of sat; the map is homogeneous
    scale = 1e-6 * min(ctrl_gains.lam) / (1.0 + max(map(max, (ctrl_gains.c, ctrl_gains.alpha,
                                                                ctrl_gains.kappa))))

    def step(x: Vector) -> Vector:
        q, dq, dqf, x1h, x2h, ph, qp, taup, phf, xint = x.reshape(len(_BLOCKS), n)
        eso.state, eso.q_prev = np.vstack([x1h, x2h, ph]), qp
        filt.y, law.xi_integral = phf, xint
        dqf = velocity_pole * dqf + (1.0 - velocity_pole) * dq
        tau, _ = law.compute(q, dqf, zero, zero, zero, phf, model)
        phf_new = filt.update(eso.update(q, taup, model))
        acc = model.m_inv @ tau
        return np.concatenate([q + dt * dq + 0.5 * dt * dt * acc, dq + dt * acc, dqf,
                               eso.x1_hat, eso.x2_hat, eso.phi_hat, eso.q_prev, tau, phf_new,
                               law.xi_integral])

    # The xi integral moves only inside sum-free directions: xi = X e and every column of X sums
    # to 0 (Eq. 20 is cyclic), so from its reset value 0 it stays orthogonal to (1, ..., 1); along
    # (1, ..., 1) it is a pure integrator that nothing drives. Keep only the reachable directions
    # (none for the SMC laws, where kappa = 0 and the integral feeds nothing back).
    ones = np.ones((n, 1)) / np.sqrt(n)
    basis = np.linalg.svd(np.eye(n) - ones @ ones.T)[0][:, :n - 1] if ctrl_gains.law == 'aftc_ssmc' \
        else np.zeros((n, 0))
    fixed = (len(_BLOCKS) - 1) * n
    coords = np.zeros((fixed + n, fixed + basis.shape[1]))
    coords[:fixed, :fixed] = np.eye(fixed)
    coords[fixed:, fixed:] = basis
    return coords.T @ np.column_stack([step(scale * col) / scale for col in coords.T])


@dataclass(frozen=True)
class StabilityReport:
    spectral_radius: float        # max over the configurations
    margin: float                 # 1 - spectral_radius (> 0 when stable)
    worst_configuration: int      # index into the mass matrices given
    worst_joint: int              # 0-based index of the joint dominating the worst eigenvector (q, dq blocks)
    worst_eigenvalue: complex
    radii: tuple                  # spectral radius per configuration


def closed_loop_stability(eso_gains: EsoGains, ctrl_gains: ControllerGains,
                          mass_matrices: Sequence[ArrayLike], dt: float,
                          velocity_pole: float = 0.0) -> StabilityReport:
    """Spectral radius of the sampled loop over mass matrices M(q_j) (see module docstring)."""
    radii: list[float] = []
    worst: tuple[int, Any, Vector] | None = None
    for j, m in enumerate(mass_matrices):
        eig, vec = np.linalg.eig(closed_loop_matrix(eso_gains, ctrl_gains, m, dt, velocity_pole))
        i = int(np.argmax(np.abs(eig)))
        radii.append(float(abs(eig[i])))
        if worst is None or radii[-1] > radii[worst[0]]:
            worst = (j, eig[i], vec[:, i])
    if worst is None:
        raise ValueError('closed_loop_stability needs at least one mass matrix')
    j, lam, v = worst
    n = np.asarray(mass_matrices[j]).shape[0]
    joint = int(np.argmax(np.abs(v[:n]) + np.abs(v[n:2 * n])))
    rho = max(radii)
    return StabilityReport(rho, 1.0 - rho, j, joint, complex(lam), tuple(radii))


def validate_closed_loop(eso_gains: EsoGains, ctrl_gains: ControllerGains,
                         mass_matrices: Sequence[ArrayLike], dt: float,
                         velocity_pole: float = 0.0, where: str = '') -> StabilityReport:
    """Raise GainError if the sampled loop is not stable (spectral radius >= 1); else report."""
    rep = closed_loop_stability(eso_gains, ctrl_gains, mass_matrices, dt, velocity_pole)
    if rep.spectral_radius >= 1.0:
        raise GainError(
            f'{where or ctrl_gains.law}: sampled closed loop unstable at dt = {dt} s: spectral '
            f'radius {rep.spectral_radius:.4f} >= 1 (worst configuration {rep.worst_configuration}, '
            f'joint {rep.worst_joint + 1}, eigenvalue {rep.worst_eigenvalue:.4f})')
    return rep


def mass_matrices_at(model: RobotModel, configurations: Iterable[ArrayLike]) -> list[Matrix]:
    """M(q) of the model at each configuration (e.g. configuration_grid(...) plus q(0))."""
    return [model.mass_matrix(np.asarray(q, dtype=float)) for q in configurations]


def configuration_grid(lower: Iterable[float], upper: Iterable[float],
                       points: int = 3) -> list[Vector]:
    """All combinations of `points` evenly spaced values per joint in [lower_i, upper_i]."""
    axes = [np.linspace(lo, hi, points) for lo, hi in zip(lower, upper)]
    return [np.array(c) for c in np.stack(np.meshgrid(*axes, indexing='ij'), -1).reshape(-1, len(axes))]

