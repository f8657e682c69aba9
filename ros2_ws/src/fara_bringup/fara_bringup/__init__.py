"""Plain-Python bring-up of the FARA-AT2 FTC graph: the equivalent of a ROS launch file."""
