"""Recorder of the FARA-AT2 FTC graph: rosbag2 bags in MCAP storage (`ros2 bag record -s mcap`)."""
