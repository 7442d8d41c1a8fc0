"""scanbatch's version, for the modules that write it into what they make (MCAP headers, report pages)."""

__version__ = "0.1.0"
