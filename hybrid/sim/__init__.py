"""hybrid/sim: Boreas-format simulator (motion, world, radar, camera, IMU, GNSS, weather, faults).

Library entry points (imported lazily so that loading the config stays light):

* :func:`simulate_sequence` (``hybrid.sim.writer``): one sequence in the exact Boreas layout.
* :func:`simulate_recipe` (``hybrid.sim.recipe``): train/val/test splits in parallel processes.
* :class:`Motion` (``hybrid.sim.motion``): smooth real or procedural vehicle motion.
"""
from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "simulate_sequence": "hybrid.sim.writer",
    "parse_trajectory_spec": "hybrid.sim.writer",
    "simulate_recipe": "hybrid.sim.recipe",
    "load_recipe": "hybrid.sim.recipe",
    "Motion": "hybrid.sim.motion",
    "SimConfig": "hybrid.sim.config",
    "parse_fault_specs": "hybrid.sim.faults",
    "sim_calibration": "hybrid.sim.calibration",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'hybrid.sim' has no attribute {name!r}")
