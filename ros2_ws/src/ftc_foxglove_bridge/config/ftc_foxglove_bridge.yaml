# Parameters of the ftc_foxglove_bridge node (docs/interfaces.md): the graph live in Foxglove.
ftc_foxglove_bridge:
  ros__parameters:
    # Graph time: the driver's /clock, the log time of the forwarded messages (as in the bags).
    use_sim_time: true
    # The WebSocket server: loopback, as every socket of the graph (the bring-up passes 0.0.0.0
    # with FTC_NETWORK=open). Port 0 = a free port (the node logs the one it got).
    address: 127.0.0.1
    port: 8765
    # s of wall time between two polls of the graph for new topics and for the channels that
    # clients subscribed to (a topic is subscribed to only while a client watches it).
    discovery_period: 0.2
    # s of wall time between two batches of forwarded messages (every message waiting on each
    # watched topic is sent in each batch; none waits longer than this).
    forward_period: 0.02
    # messages: keep-last depth of each forwarding subscription, what waits for the next batch
    # (a 500 Hz topic queues 10 per 20 ms batch).
    queue_depth: 100
    # s a bridged service call waits for the ROS service's reply.
    service_timeout: 5.0
