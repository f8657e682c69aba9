"""The gain-override parameters of the observer and the controller nodes.

A node takes its gains from a preset (ftc_core/presets/gains.yaml) and may override some of the
ESO's (Eq. 10, 54) and the detection's values by read-only parameters; unset (or an empty list)
keeps the preset's. The overrides go through the one merge the scenario files use
(ftc_core.gains.with_overrides), so a scenario's `eso` gives the same gains in the offline
simulator and in the graph (fara_bringup.scenario_params).
"""
import math

from rcl_interfaces.msg import ParameterDescriptor

from ftc_ros_common.node_main import ConfigurationError

# parameter -> (section, field, meaning with unit)
OVERRIDES = {
    'eso.alpha': ('eso', 'alpha', '[a1, a2, a3] of the ESO polynomial s^3 + a1 s^2 + a2 s + a3 '
                  '(Eq. 10), dimensionless, Hurwitz'),
    'eso.eps': ('eso', 'eps', 'ESO eps (Eq. 10), dimensionless, 0 < eps < 1, scalar or per joint'),
    'eso.v': ('eso', 'v', 'fault-estimate low-pass coefficient v (Eq. 54), dimensionless, '
              '0 < v <= 1 (1 = no filter)'),
    'detection.lower': ('detection', 'lower', 'lower detection threshold on the torque '
                        'estimate, N m, scalar or per joint'),
    'detection.upper': ('detection', 'upper', 'upper detection threshold on the torque '
                        'estimate, N m, scalar or per joint, > lower'),
    'detection.persistence': ('detection', 'persistence', 'samples (steps) outside the band '
                              'before a joint is detected, integer >= 1'),
}


def _whole(value):
    """True for an int, or a float with an integer value (YAML may give 5.0)."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value) and value == int(value))


def _plain(value):
    """A parameter value as a Python scalar or list (rclpy gives arrays as array.array)."""
    return value if isinstance(value, (bool, int, float, str)) or value is None else list(value)


def declare_overrides(node, sections=('eso', 'detection'), use=''):
    """Declare the override parameters of `sections` on `node` (`use`: what the node does with
    them, for the descriptions); returns ({section: {field: value}} of the set ones, the names
    of the parameters set)."""
    overrides, named = {section: {} for section in sections}, []
    for name, (section, field, meaning) in OVERRIDES.items():
        if section not in sections:
            continue
        value = _plain(node.declare_parameter(
            name, None, ParameterDescriptor(dynamic_typing=True, read_only=True, description=(
                f'{meaning}; {use}unset keeps the preset\'s'))).value)
        if value is None or value == []:
            continue
        if field == 'persistence' and not _whole(value):
            raise ConfigurationError(f'parameter {name} = {value!r}: need an integer >= 1')
        overrides[section][field] = value
        named.append(name)
    return overrides, named
