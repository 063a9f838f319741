"""Correlated errors of the learned relative poses (``graph.learned_error_correlation = c > 0``).

Each relative pose between consecutive states i, j is a white between factor with ``(1 - c) S``
plus the error state ``E(j)`` (6-vector ``[rot, trans]``, the correlated part of that factor's
error), chained by a first-order Gauss-Markov factor ``E(j) - phi E(m) ~ N(0, (1 - phi^2) c S)``,
``phi = exp(-dt / tau)`` (the factors are in ``graphs.factors``).
"""
from __future__ import annotations

import math
from typing import Optional

import gtsam
import numpy as np
from gtsam.symbol_shorthand import E

from graphs import factors
from graphs.config import GraphConfig
from graphs.imu import US_PER_S
from graphs.types import RelativePoseMeasurement


class CorrelatedErrors:
    """The chain of correlated learned-pose errors ``E(k)`` (``graph.learned_error_correlation``).

    Each relative pose ending at state j gets a white between factor with ``(1 - c) S`` and the
    error state ``E(j)``, linked to the previous one by ``phi = exp(-dt / tau)`` over the time
    between them (an interval without relative pose just lengthens that time); the first, or
    one whose predecessor has left a fixed-lag window or measured what it did not (its rotation:
    ``rotation_measured``), starts with the prior ``N(0, c S)``. (Chained to an unmeasured
    rotation's error, whose ``S`` is 1 rad, a measured rotation's error would be free to take
    any value and the measurement would constrain nothing.)
    """

    def __init__(self, cfg: GraphConfig, use_imu: bool = True) -> None:
        self.cfg = cfg
        self.use_imu = use_imu
        self.last: Optional[tuple[int, int, bool]] = None  # (state, t_us, rotation_measured) of the latest E
        self.states: set[int] = set()

    def add(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, i: int, j: int, t_j_us: int,
            rel: RelativePoseMeasurement, max_link_s: float = math.inf) -> None:
        cfg, c = self.cfg, self.cfg.learned_error_correlation
        cov = factors.learned_covariance(rel.cov_rot_trans, cfg, self.use_imu, rel.rotation_measured, rel.planar)
        factors.add_between_correlated(graph, i, j, rel.T_i_j, (1.0 - c) * cov, cfg.robust_kernel, cfg.robust_k)
        gap_s = math.inf if self.last is None else (t_j_us - self.last[1]) / US_PER_S
        if self.last is not None and gap_s <= max_link_s and self.last[2] == rel.rotation_measured:
            phi = math.exp(-gap_s / cfg.learned_error_time_constant_s)
            factors.add_error_chain(graph, self.last[0], j, phi, (1.0 - phi * phi) * c * cov)
        else:
            factors.add_error_prior(graph, j, c * cov)
        values.insert(E(j), np.zeros(6))
        self.last = (j, int(t_j_us), bool(rel.rotation_measured))
        self.states.add(j)
