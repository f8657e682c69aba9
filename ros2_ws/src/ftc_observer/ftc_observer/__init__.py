"""Extended state observer node: estimates the lumped uncertainties and actuator faults of the FARA-AT2 (paper Eq. 10, 54)."""
