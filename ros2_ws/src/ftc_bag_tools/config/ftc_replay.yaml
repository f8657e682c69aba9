# Parameters of the ftc_replay node (docs/interfaces.md): `ros2 bag play` for the graph's bags.
# scripts/replay_bag.py BAG [flags] sets the same parameters from its command line.
# Every parameter is read at start-up (read-only afterwards).
ftc_replay:
  ros__parameters:
    # The replay is a clock source (like the driver in lockstep): it runs on the wall clock.
    use_sim_time: false
    # The bag: a rosbag2 directory (metadata.yaml + MCAP) or one .mcap file. Required: pass
    # -p bag:=/path/to/bag (empty here, which the node refuses).
    bag: ''
    # Speed factor, dimensionless (> 0): bag seconds per wall second.
    rate: 1.0
    # Play again and again until stopped (SIGINT / SIGTERM).
    loop: false
    # Bag topics to replay by name and/or a Python regex matched in full (union); both empty =
    # every topic. `topics` and `remap` are not set here (rcl cannot type an empty list):
    # pass -p "topics:=['/joint_states']" -p "remap:=['/old:=/new']".
    topic_regex: ''
    # s of bag time skipped at the start (latched topics still get their latest value).
    start_offset: 0.0
    # Publish /clock from the bag time (at every message time, and at least clock_rate Hz of bag
    # time in gaps); a recorded /clock is then not replayed.
    clock: false
    clock_rate: 100.0
    # messages: keep-last depth of the volatile publishers (transient-local ones keep the
    # recorded depth, 1 when unknown).
    queue_depth: 1000
    # s of wall time: before playing, up to `wait_for_subscribers` until every publisher has a
    # subscriber (N with a min_subscribers rule "TOPIC:=N", not set here: a list), then `delay`;
    # at the end, up to `ack_timeout` for reliable acknowledgements.
    delay: 0.0
    wait_for_subscribers: 0.0
    ack_timeout: 5.0
    # s of wall time between two progress lines; 0 = none.
    progress_period: 1.0
