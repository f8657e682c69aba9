# Le & Kang Sec. 6.3.2: the multiple-fault experiment on the FARA-AT2 at 500 Hz.
name: exp_multiple_faults
description: >-
  Multiple faults from k = 5000 (t = 10 s; Eq. 56: f_1 = 30, rho_2 = 0.4 sin(pi k/2400),
  f_2 = -60 sin(pi k/2400), rho_3 = -0.7) while tracking Eq. 53; AFTC-SMC against AFTC-SSMC,
  500 Hz, the 2048-line encoders, and a plant that differs from the nominal model
  (docs/reproduction.md).
paper: Sec. 6.3.2, Eq. 53 and 56, Figs. 13-15
duration: 40.0
dt: 0.002
trajectory: paper_experiment
gains: paper_experiment
controllers: [aftc_smc, aftc_ssmc]
encoder: {velocity_cutoff_hz: 0.0}
model_error: {payload_mass: 1.0, mass_scale: 1.1, friction_scale: 2.0}
faults: eq56
substeps: 1
reconfiguration: false       # the paper's law, not acting on a classified failed joint
