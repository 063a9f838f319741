"""End-to-end pipeline: network inference over sequences, smoothing, evaluation, streaming."""
