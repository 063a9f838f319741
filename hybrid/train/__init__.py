"""hybrid/train."""
