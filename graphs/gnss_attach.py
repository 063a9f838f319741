"""Where a GNSS fix enters the graph: at the nearest state or interpolated between the two around
it (``graph.gnss_attach``), with the antenna's lever arm; and the antenna position the graph
predicts there, which the innovation gate (``graphs.gnss_gate``) tests each fix against."""
from __future__ import annotations

import logging
from typing import Sequence

import gtsam
import numpy as np

from graphs import factors
from graphs.config import GnssAttach, GraphConfig, RobustKernel
from graphs.gnss_gate import GnssGate, antenna_prediction
from graphs.imu import US_PER_S
from graphs.types import GnssFix, SmootherResult

logger = logging.getLogger(__name__)


def gnss_sigma(fix: GnssFix, cfg: GraphConfig) -> np.ndarray:
    """The fix's own sigmas [m], or ``graph.gnss_sigma_m`` for every axis when set."""
    return fix.sigma_m if cfg.gnss_sigma_m is None else np.full(3, cfg.gnss_sigma_m)


def gnss_prediction(fix: GnssFix, T_w_i: np.ndarray, T_w_j: np.ndarray, t_i_us: int, t_j_us: int,
                     cov_rot_trans: np.ndarray, cfg: GraphConfig) -> tuple[np.ndarray, np.ndarray]:
    """The antenna position the graph predicts at ``fix.t_us`` between states i and j (as
    :func:`attach_gnss` attaches the fix) and its (3, 3) covariance from ``cov_rot_trans``."""
    if cfg.gnss_attach is GnssAttach.INTERPOLATED and t_j_us > t_i_us:
        alpha = (fix.t_us - t_i_us) / (t_j_us - t_i_us)
    else:  # nearest state
        alpha = 0.0 if fix.t_us - t_i_us <= t_j_us - fix.t_us else 1.0
    T_n = T_w_j if alpha >= 0.5 else T_w_i
    pos, cov = antenna_prediction(T_n, cov_rot_trans, np.asarray(cfg.gnss_lever_arm_m, dtype=float))
    return pos + (1.0 - alpha) * T_w_i[:3, 3] + alpha * T_w_j[:3, 3] - T_n[:3, 3], cov


def gate_gnss_posterior(gnss: Sequence[GnssFix], t_us: np.ndarray, result: SmootherResult,
                         cfg: GraphConfig) -> tuple[list[GnssFix], GnssGate]:
    """Gate each fix against a solved trajectory and its marginals (the batch route that has
    no ISAM2 pass to predict from)."""
    gate = GnssGate(cfg.gnss_gate_chi2, cfg.gnss_gate_max_consecutive)
    kept = []
    for fix in sorted(gnss, key=lambda f: f.t_us):
        if t_us.size == 1:
            i, j = 0, 0
        else:
            i = min(max(int(np.searchsorted(t_us, fix.t_us, side="right")) - 1, 0), t_us.size - 2)
            j = i + 1
        cov = result.cov_rot_trans[j]
        pos, P = gnss_prediction(fix, result.T_w_b[i], result.T_w_b[j], int(t_us[i]), int(t_us[j]),
                                  cov if np.all(np.isfinite(cov)) else np.zeros((6, 6)), cfg)
        if gate.test(fix, pos, P, gnss_sigma(fix, cfg)):
            kept.append(fix)
    return kept, gate


def attach_gnss(graph: gtsam.NonlinearFactorGraph, fix: GnssFix, i: int, t_i_us: int,
                 t_j_us: int, cfg: GraphConfig, kernel: RobustKernel = RobustKernel.NONE) -> bool:
    """Attach ``fix`` (with ``t_i_us <= fix.t_us <= t_j_us``) to state i, j = i + 1 or both.

    Returns False (and logs) when ``nearest_state`` finds no state within ``gnss_max_offset_s``.
    """
    arm = np.asarray(cfg.gnss_lever_arm_m, dtype=float)
    sigma = gnss_sigma(fix, cfg)
    if cfg.gnss_attach is GnssAttach.INTERPOLATED and t_j_us > t_i_us:
        alpha = (fix.t_us - t_i_us) / (t_j_us - t_i_us)
        factors.add_gnss_interpolated(graph, i, i + 1, alpha, fix.pos_enu, sigma, arm, kernel)
        return True
    before_us, after_us = fix.t_us - t_i_us, t_j_us - fix.t_us
    k, dt_us = (i, before_us) if before_us <= after_us else (i + 1, after_us)
    if dt_us > cfg.gnss_max_offset_s * US_PER_S:
        logger.debug("GNSS fix at t=%d us is %.3f s from the nearest state (max %.3f s): skipped",
                       fix.t_us, dt_us / US_PER_S, cfg.gnss_max_offset_s)
        return False
    factors.add_gnss(graph, k, fix.pos_enu, sigma, arm, kernel)
    return True
