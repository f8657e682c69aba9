# ftc_observer: extended state observer (Eq. 10), filter (Eq. 54) and fault detection.
# Every parameter is read at start-up (read-only afterwards). docs/interfaces.md has the table.
ftc_observer:
  ros__parameters:
    use_sim_time: true            # graph time from the driver's /clock
    preset: paper_experiment      # eso + detection sections of ftc_core/presets/gains.yaml
                                  # (paper_experiment | paper_simulation)
    dt: 0.002                     # s, control period (stamps are k dt)
    # Optional overrides of the preset (left unset here: the preset's values are used).
    # Validated by ftc_core.gains.EsoGains / DetectionSettings; a bad value stops the node.
    # eso.alpha: [2.0, 3.0, 0.3]  # a1, a2, a3 (Hurwitz: all > 0, a1 a2 > a3), dimensionless
    # eso.eps: 0.01               # 0 < eps < 1, scalar or [e1, e2, e3], dimensionless
    # eso.v: 0.05                 # filter coefficient, 0 < v <= 1 (1 = no filter)
    # detection.lower: -10.0      # N m, scalar or per joint
    # detection.upper: 10.0       # N m, scalar or per joint, > lower
    # detection.persistence: 5    # samples outside the band before a joint is detected
