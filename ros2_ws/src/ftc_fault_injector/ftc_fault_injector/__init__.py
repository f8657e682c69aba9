"""Fault-injector node: typed services to inject, clear and list actuator faults (paper Eq. 4-6)."""
