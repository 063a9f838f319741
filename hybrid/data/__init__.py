"""hybrid/data."""
