"""Simulated 500 Hz FARA-AT2 joint driver: plant, friction, encoders, actuator faults and drive safety."""
