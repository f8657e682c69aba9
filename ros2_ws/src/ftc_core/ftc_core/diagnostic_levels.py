"""The levels of a diagnostic_msgs/DiagnosticStatus (bytes), for core code that decides them."""

OK, WARN, ERROR = b'\x00', b'\x01', b'\x02'
