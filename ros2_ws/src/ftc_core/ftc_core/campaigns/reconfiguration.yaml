# Reconfiguration on and off: one joint locked in place or totally failed (rho = 1), on each joint
# at two onsets, AFTC-SMC and AFTC-SSMC, on the experiment setting. 48 cases of 14 s. With
# reconfiguration the controller takes the joint the observer classifies stuck / total_failure out
# of its law (ftc_core/controller.py; docs/core_models.md). docs/campaigns.md shows the figure.
name: reconfiguration
description: >-
  Lock in place and total failure on each joint from t = 4 s or 7 s, tracking Eq. 53 with AFTC-SMC
  and AFTC-SSMC (the paper's experiment gains, payload 1 kg, link masses +10 %, friction x2 as
  exp_single_fault), each with reconfiguration off (the paper's law) and on; 14 s per case.
base: exp_single_fault
overrides: {duration: 14.0}
axes:
  kind: [lock_in_place, total_failure]
  joint: [1, 2, 3]
  onset: [4.0, 7.0]
  reconfiguration: [false, true]
  controller: [aftc_smc, aftc_ssmc]
