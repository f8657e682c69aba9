"""diagnostic_msgs helpers: one DiagnosticStatus per component of a node, named '<node>: <part>'."""
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
HARDWARE_ID = 'fara_at2'


def status(name, level, message, **values):
    """A DiagnosticStatus with key-value pairs (values formatted with str or %.6g for floats)."""
    pairs = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
             for k, v in values.items()]
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=HARDWARE_ID,
                            values=pairs)


def values(diagnostic):
    """The key-value pairs of a DiagnosticStatus as a dict of strings (what status() wrote)."""
    return {pair.key: pair.value for pair in diagnostic.values}


def array(stamp, statuses):
    """A DiagnosticArray stamped `stamp` (builtin_interfaces/Time)."""
    return DiagnosticArray(header=Header(stamp=stamp), status=list(statuses))
