"""A chain file (YAML, ROS1 and ROS 2 layouts) and running its filters over batches; depends on scanbatch.filters."""
