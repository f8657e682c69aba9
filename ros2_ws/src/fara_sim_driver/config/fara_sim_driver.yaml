# fara_sim_driver: the simulated 500 Hz FARA-AT2 joint driver (plant, encoders, faults, safety).
# Units: SI (s, rad, kg, m, Hz). Every parameter is described in docs/interfaces.md.
fara_sim_driver:
  ros__parameters:
    # The driver is the source of /clock; it never runs on a /clock of its own (use_sim_time
    # true is overridden to false with a log line).
    use_sim_time: false
    clock_mode: realtime            # realtime | lockstep
    dt: 0.002                       # s, control period (500 Hz); a whole number of ns
    plant_substeps: 1               # RK4 steps per period
    initial_positions: [0.0, 0.0, 0.0]   # rad, start pose (URDF joint order), inside the limits
    model_error:                    # plant model uncertainty of Eq. 2 (nominal by default)
      payload_mass: 0.0             # kg, point mass on link_3
      # payload_com: [0.0, 0.0, 0.0]  # m, in link_3; leave out for the tool-flange origin
      mass_scale: 1.0               # multiplies every link's mass and inertia
      friction_scale: 1.0           # multiplies Coulomb and viscous friction (Eq. 44)
    encoder:
      ideal: false                  # true: report the true q, dq (no quantisation)
      velocity_cutoff_hz: 0.0       # Hz, low-pass on the count-difference velocity; 0 = none
    watchdog_cycles: 25             # realtime: periods without a valid command before the brakes engage
    lockstep_watchdog_timeout: 1.0  # lockstep: s of wall time waiting for a command before they engage
    resend_period: 0.1              # s of wall time between resends of a state being waited on
    autostart: true                 # false: hold step 0 until the ~/start service is called
    duration: 0.0                   # s of graph time after which the driver stops; 0 = no end
    clock_period: 0.05              # s of graph time between /clock messages (20 Hz); 0 = every period
    status_period: 0.1              # s between /sim/driver_status (10 Hz) and at every change; 0 = every period
