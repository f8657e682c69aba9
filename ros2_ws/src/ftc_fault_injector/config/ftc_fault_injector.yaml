# Parameters of the ftc_fault_injector node (docs/interfaces.md).
ftc_fault_injector:
  ros__parameters:
    # Graph time: the driver's /clock (every node of the graph runs on it).
    use_sim_time: true
    # Control period of the loop [s] (the driver's dt): a sine fault must stay below its
    # Nyquist rate 1 / (2 dt); a bias within 3 x the joint's peak torque (docs/core_models.md).
    dt: 0.002
    # Faults loaded at start: '' (none), a paper preset (eq45, eq50, eq51_c1, eq51_c2, eq51_c3,
    # eq52, eq55, eq56) or the path of a YAML file with a list of fault mappings
    # ({kind, joint (name or 1-based number), start [s], duration [s], profile, amplitude,
    # offset, frequency [Hz], phase [rad], rise_time [s]}).
    schedule: ''
