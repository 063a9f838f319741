"""The first body pose of an estimate, ``T_w_b0``: it defines the world frame ``w``.

Ground truth is never used for it: the identity (a local frame), a pose the user gives, or the
first GNSS fix (ENU) with the heading of the GNSS track.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from graphs.config import GraphConfig
from graphs.types import GnssFix
from hybrid.errors import ConfigError, DataError

# The first GNSS fix at least this far from the first one gives the initial heading [m].
GNSS_HEADING_BASELINE_M = 20.0
# How many fixes beyond that baseline vote (median) on the heading point: one outlier among
# them is outvoted; more votes reach farther along the track, where a curve bends the chord.
GNSS_HEADING_VOTES = 3


def parse_pose(text: str) -> np.ndarray:
    """(4, 4) pose from 12 numbers (comma or space separated): the first three rows of
    ``T_w_applanix``, row-major, as one line of a Boreas odometry file without its stamp.

    Raises:
        ConfigError: not 12 finite numbers, or not a rigid transform.
    """
    parts = text.replace(",", " ").split()
    try:
        vals = np.array([float(p) for p in parts])
    except ValueError as err:
        raise ConfigError(f"--initial-pose {text!r}: expected 12 numbers (rows 1-3 of T_w_applanix), "
                          "'identity' or 'gnss'") from err
    if vals.size != 12 or not np.all(np.isfinite(vals)):
        raise ConfigError(f"--initial-pose: expected 12 finite numbers (rows 1-3 of T_w_applanix, "
                          f"row-major), got {vals.size}")
    T = np.eye(4)
    T[:3, :] = vals.reshape(3, 4)
    R = T[:3, :3]
    if np.max(np.abs(R.T @ R - np.eye(3))) > 1e-4 or np.linalg.det(R) <= 0:
        raise ConfigError("--initial-pose: the 3x3 rotation part is not a rotation "
                          f"(|R^T R - I| = {np.max(np.abs(R.T @ R - np.eye(3))):.2e})")
    return T


def pose_from_gnss(fixes: list[GnssFix], lever_arm_b_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(4, 4) ``T_enu_b`` at the first fix: level, heading along the GNSS track (towards the
    first fix ``GNSS_HEADING_BASELINE_M`` away: the body's y axis is forward), the body origin
    at the antenna position minus the rotated lever arm.

    Raises:
        DataError: no fixes, or the track never moves that far.
    """
    if not fixes:
        raise DataError("--initial-pose gnss: the sequence has no GNSS fixes")
    p0 = np.asarray(fixes[0].pos_enu, float)
    far = _heading_fix(fixes)
    if far is None:
        raise DataError(f"--initial-pose gnss: the GNSS track never moves {GNSS_HEADING_BASELINE_M} m "
                        "from its first fix (no heading)")
    d = np.asarray(far.pos_enu, float)[:2] - p0[:2]
    yaw = float(np.arctan2(-d[0], d[1]))  # R = Rz(yaw) maps body y (forward) onto d
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = p0 - T[:3, :3] @ np.asarray(lever_arm_b_m, float)
    return T


def _heading_fix(fixes: list[GnssFix]) -> GnssFix | None:
    """The fix the initial heading points at: the first ``GNSS_HEADING_VOTES`` fixes at least
    ``GNSS_HEADING_BASELINE_M`` from the first one, reduced to their component-wise median (stamp
    and sigma of the middle one). A single outlier fix (a multipath jump lands far from the first
    fix at once) cannot set the heading on its own: it is outvoted by its neighbours."""
    p0 = np.asarray(fixes[0].pos_enu, float)
    far = [f for f in fixes
           if np.linalg.norm(np.asarray(f.pos_enu, float)[:2] - p0[:2]) >= GNSS_HEADING_BASELINE_M]
    if not far:
        return None
    votes = far[:GNSS_HEADING_VOTES]
    pos = np.median(np.array([f.pos_enu for f in votes], float), axis=0)
    mid = votes[len(votes) // 2]
    return dataclasses.replace(mid, pos_enu=pos)


def gnss_start_sigmas(fixes: list[GnssFix]) -> tuple[float, float]:
    """Prior sigmas ``(rot [rad], pos [m])`` of a first pose from :func:`pose_from_gnss`: the
    first fix's largest sigma for the position; for the heading, the two fixes' noise across
    their baseline, ``sqrt(s0^2 + s1^2) / |d|`` (roll and pitch get the same, observable from
    gravity through the IMU)."""
    far = _heading_fix(fixes)
    s0 = float(np.max(fixes[0].sigma_m))
    s1 = float(np.max(far.sigma_m)) if far is not None else s0
    d = (np.linalg.norm(np.asarray(far.pos_enu, float)[:2] - np.asarray(fixes[0].pos_enu, float)[:2])
         if far is not None else GNSS_HEADING_BASELINE_M)
    return float(np.hypot(s0, s1) / d), s0


def gnss_start_graph(cfg: GraphConfig, fixes: list[GnssFix]) -> GraphConfig:
    """``cfg`` with the first-state priors of a GNSS start (:func:`gnss_start_sigmas`): the
    default priors (mm, mrad) are for a known start and would hold a GNSS heading error fixed."""
    rot, pos = gnss_start_sigmas(fixes)
    return dataclasses.replace(cfg, prior_rot_sigma_rad=max(rot, cfg.prior_rot_sigma_rad),
                               prior_pos_sigma_m=max(pos, cfg.prior_pos_sigma_m))


def initial_pose(spec: str | None, fixes: list[GnssFix] = (), lever_arm_b_m=(0.0, 0.0, 0.0)
                 ) -> np.ndarray:
    """The first body pose ``T_w_b0``: ``None``/``identity``; ``gnss`` (:func:`pose_from_gnss`);
    or 12 numbers (:func:`parse_pose`)."""
    if spec is None or spec == "identity":
        return np.eye(4)
    if spec == "gnss":
        return pose_from_gnss(list(fixes), lever_arm_b_m)
    return parse_pose(spec)
