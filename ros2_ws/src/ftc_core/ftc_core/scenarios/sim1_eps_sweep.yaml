# Le & Kang Sec. 5.1 (Simulation 1): the ESO's eps trade-off between peaking and convergence.
name: sim1_eps_sweep
description: >-
  Single fault on joint 2 (Eq. 45: rho_2 = 0.4 sin(pi t), f_2 = 60 sin(pi t/2) for t > 5 s)
  while tracking Eq. 43 with AFTC-SSMC; the ESO's eps = 0.1, 0.01, 0.001 (alpha = 8, 28, 7).
  Continuous-time study in the paper: run at 0.5 ms (the 500 Hz loop is unstable with these
  gains on this arm, docs/reproduction.md), ideal sensing, ideal actuators, exact model; three
  more variants start the ESO 1 mrad off the true position.
paper: Sec. 5.1, Eq. 43-45, Fig. 2
duration: 20.0
dt: 0.0005
trajectory: paper_simulation
gains: paper_simulation
controllers: [aftc_ssmc]
encoder: ideal
actuator_limits: false   # ideal actuators: the paper's MATLAB study mentions no limit
faults: eq45
variants:
  - {label: eps = 0.1, eso: {eps: 0.1}}
  - {label: eps = 0.01, eso: {eps: 0.01}}
  - {label: eps = 0.001, eso: {eps: 0.001}}
  # The variants above start the ESO at the true state (x1_hat = q(0), x2_hat = 0 = dq(0)), so
  # there is no initial observer error for the high gain to amplify. These start its position
  # estimate 1 mrad (0.06 deg) off, as an observer whose
  # integrators are not initialised at the measurement; the peaking of Fig. 2b can then appear.
  - {label: eps = 0.1 x1 off 1 mrad, eso: {eps: 0.1}, eso_initial_error: {x1: [0.001, 0.001, 0.001]}}
  - {label: eps = 0.01 x1 off 1 mrad, eso: {eps: 0.01}, eso_initial_error: {x1: [0.001, 0.001, 0.001]}}
  - {label: eps = 0.001 x1 off 1 mrad, eso: {eps: 0.001}, eso_initial_error: {x1: [0.001, 0.001, 0.001]}}
reconfiguration: false       # the paper's law, not acting on a classified failed joint
