"""rclpy-free core of the FARA-AT2 fault-tolerant control graph (see docs/architecture.md)."""
