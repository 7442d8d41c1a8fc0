"""Chain configuration (YAML), the filter registry, and running a chain over batches."""
