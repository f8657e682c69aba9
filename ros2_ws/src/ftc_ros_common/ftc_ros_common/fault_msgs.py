"""ftc_interfaces/FaultSpec messages <-> ftc_core.faults.FaultSpec.

The message always carries every field; unset numbers are 0 and an unset profile is ''; the joint
is a name ('joint_2') or its 1-based number as text ('2'), as in a scenario file. The core
validates the fields (ftc_core.faults.FaultSpec.from_dict), so a message is accepted by the
injector exactly when the core accepts it. duration = 0 in a message means until cleared
(FaultSpec.msg), so an unset duration is not a fault that never acts.
"""
import math

from ftc_core.faults import FaultSpec
from ftc_interfaces.msg import FaultSpec as FaultSpecMsg

_NUMBERS = ('amplitude', 'offset', 'frequency', 'phase', 'rise_time', 'start')


def spec_from_msg(msg, joint_names):
    """Validated core FaultSpec from a message; raises FaultSpecError with the reason."""
    fields = {name: float(getattr(msg, name)) for name in _NUMBERS}
    fields['duration'] = math.inf if msg.duration == 0.0 else float(msg.duration)
    joint = msg.joint.strip()     # a name, or the joint's 1-based number as text ('2')
    fields.update(kind=msg.kind, joint=int(joint) if joint.isdigit() else msg.joint,
                  profile=msg.profile or None)
    return FaultSpec.from_dict(fields, joint_names)


def spec_to_msg(spec, joint_names, fault_id=0):
    """Message of a core FaultSpec (duration inf is written as 0, until cleared)."""
    msg = FaultSpecMsg(id=fault_id, joint=joint_names[spec.joint], kind=spec.kind,
                       profile=spec.profile or '')
    for name in _NUMBERS:
        setattr(msg, name, float(getattr(spec, name)))
    msg.duration = 0.0 if math.isinf(spec.duration) else float(spec.duration)
    return msg
