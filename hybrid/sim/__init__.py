"""hybrid/sim."""
