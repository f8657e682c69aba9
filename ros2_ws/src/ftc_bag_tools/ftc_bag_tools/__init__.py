"""Reading, analysing and replaying rosbag2 MCAP recordings of the FARA-AT2 FTC graph."""
