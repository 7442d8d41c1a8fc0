"""MCAP files and streams: scanbatch's own reader (chunks whole, only scans unpacked) and writer."""
