# Le & Kang Sec. 5.3 (Simulation 3) as a campaign: a constant loss of effectiveness rho_2 on joint 2
# with the Eq. 51 bias f_2 = 60 sin(pi t / 2) from 5 s, the three laws. The paper's cases are
# rho_2 = 0.1 (C1), 0.5 (C2) and 0.9 (C3); 0.7 and 0.8 are added to locate where each law stops
# being stable on this arm (the joint-2 torque limit of 229.2 N m, docs/reproduction.md claim 4).
# The rho_2 = 0.1 / 0.5 / 0.9 cases are the scenario sim3_loe_sweep's variants C1 / C2 / C3 run
# with our arm's limits.
name: paper_sim3
description: >-
  Simulation 3 of Le & Kang (Sec. 5.3, Eq. 51, Figs. 5-6, Remark 1): rho_2 = 0.1, 0.5, 0.7, 0.8,
  0.9 (constant, from 5 s) with f_2 = 60 sin(pi t / 2), tracking Eq. 43 with PFTC-SMC, AFTC-SMC
  and AFTC-SSMC; 0.5 ms, ideal sensing, exact model, our arm's torque limits and end stops, 20 s.
base: sim3_loe_sweep
# our arm's actuators (torque limits and end stops), where the stability boundary lies; the
# scenario itself runs the paper's ideal actuators. The campaign's faults replace the variant's.
variant: C3 rho2 = 0.9 our limits
axes:
  kind: [loss_of_effectiveness]
  joint: [2]
  magnitude: [0.1, 0.5, 0.7, 0.8, 0.9]
  profile: [constant]
  onset: [5.0]
  controller: [pftc_smc, aftc_smc, aftc_ssmc]
extra_faults:
  - {kind: bias, joint: 2, profile: sine, amplitude: 60.0, frequency: 0.25}   # Eq. 51, from the onset
