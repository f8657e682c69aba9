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
    # messages: keep-last depth of each forwarding subscription.
    queue_depth: 10
    # s a bridged service call waits for the ROS service's reply.
    service_timeout: 5.0
