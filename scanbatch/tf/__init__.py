"""Transforms from the recording (buffer.py), TF message decoding (messages.py), scan projection
with laser_geometry's semantics (project.py) and PointCloud2 output (cloud.py)."""
