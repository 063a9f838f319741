"""Batch and incremental smoothers over poses X(k), velocities V(k) and IMU biases B(k).

One state per stamp (a radar scan, 4 Hz in Boreas). Between consecutive states the graph holds
the learned relative pose (a between factor) and, when IMU data is used, a combined IMU factor;
GNSS fixes attach to the nearest state or interpolate between the two around them. The first
state has priors (pose, and velocity + bias with IMU). Without IMU (``use_imu=False``) only the
poses exist, and velocity and bias in the results are NaN. With
``graph.learned_error_correlation`` the learned relative poses also carry error states E(k).

One concept per file: the first state (``initial_state.py``), the factors at and between
states (``intervals.py``), GNSS attachment (``gnss_attach.py``) and its gate (``gnss_gate.py``),
the correlated errors (``correlated_errors.py``), the batch smoother (``batch.py``: building,
solving, marginals) and the incremental one (``incremental.py``). :func:`run_smoother` picks
one by ``graph.solver``.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from graphs.batch import BatchSmoother
from graphs.config import GraphConfig, SolverKind
from graphs.incremental import run_incremental
from graphs.initial_state import InitialState
from graphs.types import GnssFix, ImuSamples, RelativePoseMeasurement, SmootherResult


def run_smoother(t_us: np.ndarray, rel_poses: Sequence[RelativePoseMeasurement], imu: Optional[ImuSamples],
                 gnss: Sequence[GnssFix], init: InitialState, cfg: GraphConfig,
                 gravity_mps2: float, accepted: Optional[list[GnssFix]] = None) -> SmootherResult:
    """Smooth a whole sequence with the solver chosen by ``cfg.solver``.

    The incremental route feeds the states in order; its relative poses must join consecutive
    states (a missing one means IMU-only propagation for that interval). ``accepted`` (a list)
    receives the GNSS fixes the incremental route's gate let into the graph.
    """
    if cfg.solver is SolverKind.BATCH:
        return BatchSmoother(cfg, gravity_mps2).solve(t_us, rel_poses, imu, gnss, init)
    return run_incremental(t_us, rel_poses, imu, gnss, init, cfg, gravity_mps2, accepted)
