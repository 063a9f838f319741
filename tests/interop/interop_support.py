"""Helpers shared by the interop tests (kept out of conftest.py so tests can import them)."""
from __future__ import annotations


def ground_truth_beside_predictions() -> bool:
    """Whether run-sequence writes the ground truth beside each prediction and both protocols
    into metrics.json (the one-engine pipeline, ``hybrid.engine.replay``)."""
    try:
        import hybrid.engine.replay  # noqa: F401
    except ImportError:
        return False
    return True
