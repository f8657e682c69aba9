"""Foxglove bridge node of the FARA-AT2 FTC graph (bridge_node) and its rclpy-free parts."""
