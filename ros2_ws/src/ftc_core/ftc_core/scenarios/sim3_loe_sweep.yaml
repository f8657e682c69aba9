# Le & Kang Sec. 5.3 (Simulation 3): constant loss of effectiveness 0.1 / 0.5 / 0.9 on joint 2.
name: sim3_loe_sweep
description: >-
  Joint 2 fault f_2 = 60 sin(pi t/2) with a constant rho_2 = 0.1 (C1), 0.5 (C2), 0.9 (C3) for
  t > 5 s (Eq. 51) while tracking Eq. 43. The paper shows AFTC-SSMC (Figs. 5-6) and says in
  Remark 1 that PFTC-SMC and AFTC-SMC could not keep C3 stable; all three laws are run. 0.5 ms,
  ideal sensing, ideal actuators, exact model; a fourth variant runs C3 with our arm's torque
  limits and end stops.
paper: Sec. 5.3, Eq. 51, Figs. 5-6, Remark 1
duration: 20.0
dt: 0.0005
trajectory: paper_simulation
gains: paper_simulation
controllers: [pftc_smc, aftc_smc, aftc_ssmc]
encoder: ideal
actuator_limits: false   # ideal actuators: the paper's MATLAB study mentions no limit
faults: eq51_c1
variants:
  - {label: C1 rho2 = 0.1, faults: eq51_c1}
  - {label: C2 rho2 = 0.5, faults: eq51_c2}
  - {label: C3 rho2 = 0.9, faults: eq51_c3}
  # ours, not the paper's: C3 on our arm's real actuators (torque limits 229.2 / 229.2 / 95 N m
  # and end stops, docs/robot_model.md), to show the physical boundary
  - {label: C3 rho2 = 0.9 our limits, faults: eq51_c3, actuator_limits: true}
reconfiguration: false       # the paper's law, not acting on a classified failed joint
