"""rosbag2 bags in MCAP storage, without rclpy: the one bag package of the project.

    layout         what a bag is on disk: names, MCAP magic, storage presets, BagError
    metadata       metadata.yaml (rosbag2 version 9) and the run record `ftc_run`
    qos            offered QoS profiles as rosbag2 writes them, and the QoS that fits them
    type_registry  message definitions and type hashes (rosbags), message classes by name
    topics         which topics to record (TopicFilter)
    writing        BagWriter: a bag as `ros2 bag record -s mcap` writes it, chunks closed in time
    recovery       recover(): verify a bag and make a damaged or unfinished one readable
    reading        read_raw() (rosbags, any rosbag2 bag) and Bag (MCAP summary, log-time order)
    decoding       bulk decoding of a topic's CDR messages into numpy columns
    replay_plan    what the replay publishes, on which topic, when

The recorder node (ftc_recorder), the analysis and the replay node (ftc_bag_tools), the Foxglove
bridge and `ftc_bag_recover` use it; importing any of it needs no rclpy.
"""
