"""Sliding mode fault-tolerant controller node: PFTC-SMC, AFTC-SMC and AFTC-SSMC (paper Eq. 25, 46-48)."""
