# Le & Kang Sec. 5.4 (Simulation 4): faults on all three joints.
name: sim4_multiple_faults
description: >-
  Multiple faults for t > 5 s (Eq. 52: f_1 = 60, rho_2 = 0.4 sin(pi t), f_2 = 60 sin(pi t/2),
  rho_3 = 0.7 sin(pi t)) while tracking Eq. 43; PFTC-SMC, AFTC-SMC and AFTC-SSMC. 0.5 ms, ideal
  sensing, exact model.
paper: Sec. 5.4, Eq. 52, Figs. 7-8
duration: 20.0
dt: 0.0005
trajectory: paper_simulation
gains: paper_simulation
controllers: [pftc_smc, aftc_smc, aftc_ssmc]
encoder: ideal
actuator_limits: false   # ideal actuators: the paper's MATLAB study mentions no limit
faults: eq52
reconfiguration: false       # the paper's law, not acting on a classified failed joint
