# Le & Kang Sec. 5.1 (Simulation 1): the ESO's eps trade-off between peaking and convergence.
name: sim1_eps_sweep
description: >-
  Single fault on joint 2 (Eq. 45: rho_2 = 0.4 sin(pi t), f_2 = 60 sin(pi t/2) for t > 5 s)
  while tracking Eq. 43 with AFTC-SSMC; the ESO's eps = 0.1, 0.01, 0.001 (alpha = 8, 28, 7).
  Continuous-time study in the paper: run at 0.5 ms (the 500 Hz loop is unstable with these
  gains on this arm, docs/reproduction.md), ideal sensing, exact model.
paper: Sec. 5.1, Eq. 43-45, Fig. 2
duration: 20.0
dt: 0.0005
trajectory: paper_simulation
gains: paper_simulation
controllers: [aftc_ssmc]
encoder: ideal
faults: eq45
variants:
  - {label: eps = 0.1, eso: {eps: 0.1}}
  - {label: eps = 0.01, eso: {eps: 0.01}}
  - {label: eps = 0.001, eso: {eps: 0.001}}
reconfiguration: false       # the paper's law, not acting on a classified failed joint
