# Parameters of the ftc_recorder node (docs/interfaces.md): `ros2 bag record -s mcap` for the graph.
ftc_recorder:
  ros__parameters:
    # Graph time: the driver's /clock. Message log_time is graph time (replay follows the graph).
    use_sim_time: true
    # Bag directory; '' = rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory. An existing
    # directory is refused (exit code 2). The launcher passes one per run.
    output: ''
    # Topics to record by name (e.g. ['/joint_states', '/ftc/fault_estimate']) and/or a Python
    # regex matched in full; both empty = every topic of the graph, found as it appears.
    # `topics` is not set here (rcl cannot type an empty list): pass -p "topics:=['/a','/b']".
    topic_regex: ''
    # Regex (matched in full) of topics never recorded; '' = none.
    exclude_regex: ''
    # Hidden topics (a name part starting with '_') are recorded only when listed or with this.
    include_hidden_topics: false
    # JSON object describing the run (scenario, controller, gains, presets, clock mode, model
    # parameters, project version): the launcher passes it; stored as the MCAP metadata record
    # 'ftc_run' and metadata.yaml custom_data, beside the recorder's own facts.
    metadata: ''
    # s of wall time: the open MCAP chunk is closed and flushed at least this often (a SIGKILL
    # loses at most the last chunk_interval of data; ftc_bag_recover <bag> rebuilds the rest).
    chunk_interval: 1.0
    # 'none' (rosbag2's default: no compression), 'zstd_fast' or 'zstd_small' (4 MiB chunks).
    storage_preset: none
    # messages: keep-last depth of each recording subscription (reader-side buffer).
    queue_depth: 1000
    # s of wall time between two polls of the graph for new topics.
    discovery_period: 0.2
    # s of wall time between two takes of what waits on the recording subscriptions (the
    # recorder wakes at this rate, not once per message); take_period x 2000 messages/s must fit
    # in queue_depth (refused otherwise).
    take_period: 0.02
