"""The commands: ``hybrid run-sequence`` (run_sequence.py), ``hybrid evaluate`` (evaluate.py)
and their plots (plots.py); the estimation itself is :mod:`hybrid.engine`."""
