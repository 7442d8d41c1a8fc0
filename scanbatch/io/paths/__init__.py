"""Path safety: where OUTPUT may go, and writing it atomically beside its final name."""
