"""The project's exceptions.

Every error a user can cause (bad file, bad config, inconsistent sensors) is a subclass of
:class:`HybridError`. The CLI turns these, and only these, into a one-line message and exit code 2;
anything else is a bug and keeps its traceback.

Messages say what was expected, what was found, and where (file, line, sensor, units).
"""
from __future__ import annotations


class HybridError(Exception):
    """Base class of all user-facing errors of raci-hybrid."""


class ConfigError(HybridError):
    """A config file or ``--set`` override is malformed, has unknown keys or wrong types."""


class DataError(HybridError):
    """A sequence file is missing, unreadable, or has the wrong format."""


class SyncError(DataError):
    """Timestamps are non-monotonic, duplicated, out of order, or sensors do not overlap."""


class CalibrationError(DataError):
    """A calibration file is missing or is not a valid matrix/transform."""


class GraphError(HybridError):
    """The factor graph cannot be built or solved from the given inputs."""


class CheckpointError(HybridError):
    """A checkpoint is missing, unreadable, or does not match the config."""


class SimulationError(HybridError):
    """The simulator was asked for something it cannot produce (bad trajectory spec, weather...)."""


class OutputError(HybridError):
    """An output folder is unusable (a file, not writable) or would mix two runs."""
