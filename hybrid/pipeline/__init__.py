"""The commands: ``hybrid run-sequence`` (run_sequence.py), ``hybrid evaluate`` (evaluate.py:
its models in evaluated_model.py, one model on one sequence in evaluate_sequence.py, the tables
in evaluate_tables.py) and their plots (plots.py); the estimation itself is :mod:`hybrid.engine`."""
