"""Simulated GNSS fixes of an antenna on the car (``applanix/gnss.csv``).

The antenna sits at ``lever_arm_b_m`` in the body (Applanix) frame; a fix reports

    p_antenna = p_enu + R_enu_b @ lever_arm_b + bias + n,   n ~ N(0, diag(s_h, s_h, s_v)^2)

at ``rate_hz`` on a grid starting at the piece start, with an optional slow random-walk bias
(``bias[k+1] = bias[k] + K sqrt(dt) w``, ``K`` in m per sqrt(s)), and no fixes inside outages.
The CSV's sigmas are the white-noise sigmas (what a receiver would report).
"""
from __future__ import annotations

import numpy as np

from hybrid.data.gnss import GnssFixes
from hybrid.sim.config import GnssSimConfig
from hybrid.sim.motion import Motion


def in_intervals(t_s: np.ndarray, intervals: tuple[tuple[float, float], ...]) -> np.ndarray:
    """Boolean mask (N,) of times ``t_s`` [s] inside any half-open ``[start, end)`` interval."""
    t_s = np.asarray(t_s, dtype=float)
    mask = np.zeros(t_s.shape, dtype=bool)
    for lo, hi in intervals:
        mask |= (t_s >= lo) & (t_s < hi)
    return mask


def simulate_gnss(motion: Motion, cfg: GnssSimConfig, rng: np.random.Generator) -> GnssFixes:
    """GNSS fixes over ``[motion.t0_us, motion.t1_us]`` (may be empty in a full outage)."""
    t_us = motion.stamps(cfg.rate_hz)
    n = len(t_us)
    T = motion.pose(t_us)
    lever = np.asarray(cfg.lever_arm_b_m, dtype=float)
    p_ant = T[:, :3, 3] + T[:, :3, :3] @ lever
    sigma = np.array([cfg.sigma_horizontal_m, cfg.sigma_horizontal_m, cfg.sigma_vertical_m])
    # Draw order is fixed (white noise, then bias) and independent of the outages.
    white = rng.normal(0.0, 1.0, (n, 3)) * sigma
    steps = rng.normal(0.0, 1.0, (n, 3)) * cfg.bias_rw_m_rts * np.sqrt(1.0 / cfg.rate_hz)
    steps[0] = 0.0
    bias = np.cumsum(steps, axis=0)
    keep = ~in_intervals((t_us - motion.t0_us) * 1e-6, cfg.outages)
    return GnssFixes(t_us[keep], (p_ant + bias + white)[keep], np.tile(sigma, (int(keep.sum()), 1)))
