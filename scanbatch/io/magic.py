"""How each family's files begin: detecting a recording needs these bytes and nothing else (no numpy, no mcap)."""

MCAP_MAGIC = b"\x89MCAP0\r\n"  # what an MCAP file starts and ends with
BAG1_MAGIC = b"#ROSBAG V2.0\n"  # a ROS1 bag's first line
