"""ROS-side helpers shared by the FARA-AT2 FTC nodes (QoS, stamps, fault messages, diagnostics, start-up)."""
