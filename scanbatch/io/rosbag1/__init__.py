"""ROS1 bag v2.0 files: scanbatch's own reader (record by record, chunks whole) and writer."""
