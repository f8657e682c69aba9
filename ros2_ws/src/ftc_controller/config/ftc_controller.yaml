# ftc_controller: sliding mode fault-tolerant controller (PFTC-SMC, AFTC-SMC, AFTC-SSMC).
# controller and preset can be changed at run time (set_parameters or ~/set_controller, bumpless);
# the others are read at start-up. docs/interfaces.md has the table.
ftc_controller:
  ros__parameters:
    use_sim_time: true            # graph time from the driver's /clock
    controller: aftc_ssmc         # pftc_smc | aftc_smc | aftc_ssmc
    preset: paper_experiment      # gain preset of ftc_core/presets/gains.yaml
    trajectory: paper_experiment  # paper_experiment (Eq. 53) | paper_simulation (Eq. 43)
    dt: 0.002                     # s, control period (stamps are k dt)
    switch_time_constant: 0.05    # s, decay of the bumpless-transfer torque offset
    wait_for_estimate: false      # true in lockstep (the launcher sets it), false in realtime
    estimate_timeout: 0.5         # s of wall time (lockstep): then answer without compensation
    max_estimate_age: 10          # steps (realtime): an older estimate is not used
    reconfiguration: true         # take a joint classified stuck / total_failure out of the law
