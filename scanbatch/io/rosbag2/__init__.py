"""ROS 2 bag directories: metadata.yaml and storage files in mcap or sqlite3 storage."""
