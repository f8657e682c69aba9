"""Robot model loading: URDF + drive train -> :class:`~ftc_core.dynamics.RobotDynamics`.

The FARA-AT2 URDF (package ``fara_description``) is the single source of the model: kinematics,
link inertials, joint limits, Eq. 44 friction (``<dynamics damping friction>``) and the gear
ratios (``<transmission>``/``<mechanicalReduction>``). ``config/drive_train.yaml`` holds what URDF
has no tag for (rotor inertia, rated/peak motor torque, encoder lines). The loader

* builds the Pinocchio model (``pin.buildModelFromUrdf``),
* sets ``model.armature`` = gear_ratio^2 x rotor_inertia (reflected rotor inertia, computed here and
  written down nowhere),
* checks that the URDF effort limits equal peak torque x gear ratio,
* applies a :class:`ModelError`, the model uncertainty of Eq. 2 (Delta M, Delta C, Delta G from a
  payload and a mass scale, Delta F_f from a friction scale).

The plant loads with an error; the controller's nominal model and the observer load without, all
from the same files.
"""
from __future__ import annotations

import math
import pathlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
import pinocchio as pin
import yaml

from ftc_core.dynamics import RobotDynamics

__all__ = ['ModelError', 'DriveTrain', 'joint_names', 'load_robot', 'read_drive_train']

_SIMPLE_TRANSMISSION = 'transmission_interface/SimpleTransmission'


@dataclass(frozen=True)
class ModelError:
    """Model uncertainty of Eq. 2 applied to a loaded model; the default is no error.

    payload_mass : kg, >= 0, a point mass added to the last link (Delta M, Delta C, Delta G).
    payload_com : (x, y, z) m of the payload in the last link frame (``link_3``, origin on the
        elbow axis); ``None`` = the tool-flange origin (frame ``flange`` of the URDF).
    mass_scale : > 0, multiplies the mass and the rotational inertia of every moving link (COMs
        unchanged; the payload and the rotor inertia are not scaled).
    friction_scale : >= 0, multiplies both the Coulomb and the viscous coefficient of Eq. 44 on
        every joint (Delta F_f); 0 gives a frictionless arm.
    """

    payload_mass: float = 0.0
    payload_com: tuple[float, float, float] | None = None
    mass_scale: float = 1.0
    friction_scale: float = 1.0

    def __post_init__(self) -> None:
        def number(name: str) -> float:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ValueError(f'ModelError.{name} must be a real number, got {value!r}')
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f'ModelError.{name} must be finite, got {value!r}')
            object.__setattr__(self, name, value)
            return value

        if number('payload_mass') < 0.0:
            raise ValueError(f'ModelError.payload_mass must be >= 0 kg, got {self.payload_mass}')
        if number('mass_scale') <= 0.0:
            raise ValueError(f'ModelError.mass_scale must be > 0, got {self.mass_scale}')
        if number('friction_scale') < 0.0:
            raise ValueError(f'ModelError.friction_scale must be >= 0, got {self.friction_scale}')
        if self.payload_com is not None:
            try:
                com = tuple(float(c) for c in self.payload_com)
            except (TypeError, ValueError):
                raise ValueError('ModelError.payload_com must be three numbers (x, y, z) in m, '
                                 f'got {self.payload_com!r}') from None
            if len(com) != 3 or not all(math.isfinite(c) for c in com):
                raise ValueError('ModelError.payload_com must be three finite numbers (x, y, z) '
                                 f'in m, got {self.payload_com!r}')
            object.__setattr__(self, 'payload_com', com)

    @property
    def is_nominal(self) -> bool:
        """True if applying this error leaves the model unchanged."""
        return self.payload_mass == 0.0 and self.mass_scale == 1.0 and self.friction_scale == 1.0


def _frozen(values: ArrayLike, dtype: type = float) -> np.ndarray:
    a: np.ndarray = np.array(values, dtype=dtype)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class DriveTrain:
    """Per-joint drive-train data (paper Sec. 6.1), arrays of shape (n,) in URDF joint order.

    gear_ratio : motor turns per joint turn (URDF ``<mechanicalReduction>``).
    encoder_lines : lines per motor revolution of the incremental encoder (x4 in quadrature).
    rotor_inertia : motor rotor inertia [kg m^2] (motor side).
    rated_torque, peak_torque : motor torques [N m] (motor side).
    """

    gear_ratio: np.ndarray
    encoder_lines: np.ndarray
    rotor_inertia: np.ndarray
    rated_torque: np.ndarray
    peak_torque: np.ndarray
    joint_names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        n = None
        for name in ('gear_ratio', 'encoder_lines', 'rotor_inertia', 'rated_torque', 'peak_torque'):
            a = _frozen(getattr(self, name), int if name == 'encoder_lines' else float)
            if a.ndim != 1 or (n is not None and a.shape[0] != n):
                raise ValueError(f'DriveTrain.{name} must be a 1-D array of the same length as '
                                 f'the other fields, got shape {a.shape}')
            if name == 'rotor_inertia':
                if np.any(a < 0.0):
                    raise ValueError(f'DriveTrain.rotor_inertia must be >= 0, got {a}')
            elif np.any(a <= 0):
                raise ValueError(f'DriveTrain.{name} must be > 0, got {a}')
            n = a.shape[0]
            object.__setattr__(self, name, a)
        if np.any(self.peak_torque < self.rated_torque):
            raise ValueError('DriveTrain.peak_torque must be >= rated_torque')
        object.__setattr__(self, 'joint_names', tuple(self.joint_names))

    @property
    def armature(self) -> np.ndarray:
        """Reflected rotor inertia at the joint, gear_ratio^2 x rotor_inertia [kg m^2]."""
        return self.gear_ratio ** 2 * self.rotor_inertia

    @property
    def joint_peak_torque(self) -> np.ndarray:
        """Peak torque at the joint, peak_torque x gear_ratio [N m] (= URDF effort limit)."""
        return self.peak_torque * self.gear_ratio

    @property
    def joint_rated_torque(self) -> np.ndarray:
        """Continuous torque at the joint, rated_torque x gear_ratio [N m]."""
        return self.rated_torque * self.gear_ratio


def _default_urdf() -> pathlib.Path:
    from fara_description import urdf_path
    return urdf_path()


def _default_drive_train_file() -> pathlib.Path:
    from fara_description import drive_train_path
    return drive_train_path()


def _gear_ratios(urdf: pathlib.Path, joint_names: tuple[str, ...]) -> np.ndarray:
    """Gear ratio per joint from the URDF ``<transmission>`` elements (one SimpleTransmission
    per actuated joint)."""
    ratios: dict[str | None, float] = {}
    for tr in ET.parse(urdf).getroot().iter('transmission'):
        name = tr.get('name', '?')
        kind = (tr.findtext('type') or '').strip()
        joints = tr.findall('joint')
        reductions = tr.findall('actuator/mechanicalReduction')
        if kind != _SIMPLE_TRANSMISSION or len(joints) != 1 or len(reductions) != 1:
            raise ValueError(f'{urdf}: transmission {name!r} must be a {_SIMPLE_TRANSMISSION} with '
                             'one <joint> and one <actuator><mechanicalReduction>')
        joint = joints[0].get('name')
        if joint in ratios:
            raise ValueError(f'{urdf}: joint {joint!r} has more than one transmission')
        reduction = reductions[0].text
        if reduction is None:
            raise ValueError(f'{urdf}: transmission {name!r}: <mechanicalReduction> is empty')
        ratios[joint] = float(reduction)
    missing = [j for j in joint_names if j not in ratios]
    extra = [j for j in ratios if j not in joint_names]
    if missing or extra:
        raise ValueError(f'{urdf}: transmissions do not match the joints {joint_names}: '
                         f'missing {missing}, unknown {extra}')
    return np.array([ratios[j] for j in joint_names])


def read_drive_train(joint_names: tuple[str, ...], urdf: pathlib.Path | str | None = None,
                     drive_train_file: pathlib.Path | str | None = None) -> DriveTrain:
    """Drive train of the given joints: gear ratios from the URDF, the rest from the YAML file."""
    urdf = pathlib.Path(urdf) if urdf is not None else _default_urdf()
    path = (pathlib.Path(drive_train_file) if drive_train_file is not None
            else _default_drive_train_file())
    with open(path, encoding='utf-8') as f:
        cfg = yaml.safe_load(f) or {}
    try:
        motors, encoders, joints = cfg['motors'], cfg['encoders'], cfg['joints']
    except (KeyError, TypeError):
        raise ValueError(f'{path}: needs the sections motors, encoders and joints') from None
    if set(joints) != set(joint_names):
        raise ValueError(f'{path}: joints {sorted(joints)} do not match the URDF joints '
                         f'{list(joint_names)}')
    rows = []
    for j in joint_names:
        try:
            motor = motors[joints[j]['motor']]
            encoder = encoders[joints[j]['encoder']]
            rows.append((int(encoder['lines']), float(motor['rotor_inertia']),
                         float(motor['rated_torque']), float(motor['peak_torque'])))
        except (KeyError, TypeError) as exc:
            raise ValueError(f'{path}: incomplete drive-train entry for {j}: missing {exc}') from None
    lines, rotor, rated, peak = (np.array(c) for c in zip(*rows))
    return DriveTrain(gear_ratio=_gear_ratios(urdf, joint_names), encoder_lines=lines,
                      rotor_inertia=rotor, rated_torque=rated, peak_torque=peak,
                      joint_names=tuple(joint_names))


def joint_names(urdf: pathlib.Path | str | None = None) -> tuple[str, ...]:
    """The moving (non-fixed) joints of the URDF in the model's order, depth first from the root
    link as ``load_robot`` builds them, read from the XML without building the model: for a
    caller that needs only the names (a fault schedule, a message layout)."""
    urdf = pathlib.Path(urdf) if urdf is not None else _default_urdf()
    root = ET.parse(urdf).getroot()
    # parent link -> (joint, type, child)
    below: dict[str | None, list[tuple[str, str | None, str | None]]] = {}
    for joint in root.findall('joint'):                 # not those inside <transmission>
        parent, child = joint.find('parent'), joint.find('child')
        if parent is None or child is None:
            raise ValueError(f'{urdf}: joint {joint.get("name")!r} needs a <parent> and a <child>')
        name = joint.get('name')
        if name is None:
            raise ValueError(f'{urdf}: a <joint> has no name')
        below.setdefault(parent.get('link'), []).append(
            (name, joint.get('type'), child.get('link')))
    children = {child for entries in below.values() for _, _, child in entries}
    names: list[str] = []

    def walk(link: str | None) -> None:
        for name, kind, child in below.get(link, ()):
            if kind != 'fixed':
                names.append(name)
            walk(child)

    for link in root.findall('link'):
        if link.get('name') not in children:
            walk(link.get('name'))
    return tuple(names)


def _apply_model_error(model: pin.Model, error: ModelError) -> None:
    """Change ``model`` in place by ``error`` (see :class:`ModelError`)."""
    if error.mass_scale != 1.0:
        s = error.mass_scale
        for i in range(1, model.njoints):
            body = model.inertias[i]
            model.inertias[i] = pin.Inertia(body.mass * s, body.lever.copy(), body.inertia * s)
    if error.payload_mass > 0.0:
        last = model.njoints - 1
        if error.payload_com is None:
            flange = model.frames[model.getFrameId('flange')]
            if flange.parentJoint != last:
                raise ValueError('frame "flange" is not on the last link')
            com = flange.placement.translation.copy()
        else:
            com = np.array(error.payload_com)
        # Point mass: adding spatial inertias shifts the link COM and adds m r x r x terms.
        model.inertias[last] = model.inertias[last] + pin.Inertia(
            error.payload_mass, com, np.zeros((3, 3)))
    if error.friction_scale != 1.0:
        model.friction = model.friction * error.friction_scale
        model.damping = model.damping * error.friction_scale


def load_robot(model_error: ModelError | None = None, *,
               urdf: pathlib.Path | str | None = None,
               drive_train_file: pathlib.Path | str | None = None) -> RobotDynamics:
    """Build the FARA-AT2 dynamics from the URDF and the drive-train file.

    ``model_error=None`` (or ``ModelError()``) gives the nominal model. ``urdf`` and
    ``drive_train_file`` override the packaged files (tests, variants).
    """
    if model_error is None:
        model_error = ModelError()
    elif not isinstance(model_error, ModelError):
        raise TypeError(f'model_error must be a ModelError or None, got {type(model_error).__name__}')
    urdf = pathlib.Path(urdf) if urdf is not None else _default_urdf()
    model = pin.buildModelFromUrdf(str(urdf))
    joint_names = tuple(model.names[1:])
    drive = read_drive_train(joint_names, urdf, drive_train_file)
    # Effort limits are derived data: they must agree with the drive train (no second copy).
    if not np.allclose(model.effortLimit, drive.joint_peak_torque, rtol=1e-9, atol=0.0):
        raise ValueError(f'{urdf}: effort limits {model.effortLimit} != peak motor torque x gear '
                         f'ratio {drive.joint_peak_torque}')
    model.armature = np.array(drive.armature)
    _apply_model_error(model, model_error)
    return RobotDynamics(model, drive, model_error)
