# The default campaign: a map of every fault kind on every joint, four magnitudes, two profiles,
# two onsets, the plant's model error in three directions (payload, link masses, friction) and the
# three laws, on the experiment setting (500 Hz, 2048-line encoders). 2592 cases of 14 s (7 000
# steps each); docs/campaigns.md gives its run time on this machine. Its 324 cases with the onset
# at 4 s, link masses +10 % and friction x2 are the reference table's
# (tests/core/data/campaign_default_reference.csv.gz).
name: default
description: >-
  Bias (25-200 N m) and loss of effectiveness (0.25-0.95), constant or ramped in over 2 s, lock in
  place and total failure, on each joint from t = 4 s or 8 s, with the payload 0 or 1 kg at the
  flange, the link masses exact or +10 % and the friction exact or x2 against the nominal model,
  tracking Eq. 53 with PFTC-SMC, AFTC-SMC and AFTC-SSMC with the paper's experiment gains; 14 s
  per case.
base: exp_single_fault
overrides: {duration: 14.0}
axes:
  kind: [bias, loss_of_effectiveness, lock_in_place, total_failure]
  joint: [1, 2, 3]
  magnitude:
    bias: [25.0, 50.0, 100.0, 200.0]
    loss_of_effectiveness: [0.25, 0.5, 0.75, 0.95]
  profile: [constant, ramp]
  onset: [4.0, 8.0]
  payload_mass: [0.0, 1.0]
  mass_scale: [1.0, 1.1]
  friction_scale: [1.0, 2.0]
  controller: [pftc_smc, aftc_smc, aftc_ssmc]
fault:
  ramp: {rise_time: 2.0}
