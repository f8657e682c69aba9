# Le & Kang Sec. 5.2 (Simulation 2): single fault, the three laws compared.
name: sim2_single_fault
description: >-
  Single fault on joint 2 (Eq. 50: rho_2 = 0.4 sin(pi t), f_2 = 60 sin(pi t/2) for t > 5 s)
  while tracking Eq. 43; PFTC-SMC, AFTC-SMC and AFTC-SSMC with the Sec. 5.2 gains. Run at
  0.5 ms (docs/reproduction.md), ideal sensing, exact model.
paper: Sec. 5.2, Eq. 43, 46-50, Figs. 3-4
duration: 20.0
dt: 0.0005
trajectory: paper_simulation
gains: paper_simulation
controllers: [pftc_smc, aftc_smc, aftc_ssmc]
encoder: ideal
actuator_limits: false   # ideal actuators: the paper's MATLAB study mentions no limit
faults: eq50
reconfiguration: false       # the paper's law, not acting on a classified failed joint
