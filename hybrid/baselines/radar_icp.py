"""Classical radar odometry: k-strongest returns per azimuth + point-to-point ICP (no learning).

Pipeline for two consecutive polar scans ``k`` (reference) and ``k+1``:

1. :func:`extract_points`: in every azimuth, the ``k`` strongest bins above ``min_power`` and
   beyond ``min_range_m``, turned into radar-frame points ``(x, y) = r (cos a, sin a)`` with
   ``r = b * res + RADAR_RANGE_OFFSET_M`` (the cartesian convention of ARCHITECTURE.md), each with
   the time offset of its azimuth from the scan stamp; then a voxel-grid average.
2. :func:`icp_2d`: SE(2) point-to-point ICP, coarse-to-fine correspondence gates, Cauchy weights,
   closed-form weighted Kabsch per iteration.
3. Motion compensation (``deskew``): under constant velocity each point is moved to the scan stamp
   with the fraction ``alpha = dt_i / dt_scan`` of the current relative-motion estimate, and the
   registration is repeated.

The result is ``T_k_k1`` (4, 4), the pose of radar frame ``k+1`` in radar frame ``k`` (z = 0,
planar), as in ARCHITECTURE.md. Used by the simulator's tests and as a baseline.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from hybrid.baselines.returns import strongest_returns
from hybrid.data.radar import RadarScan
from hybrid.errors import DataError


@dataclass(frozen=True)
class IcpConfig:
    """Settings of the k-strongest extraction and the ICP."""

    k_strongest: int = 6
    min_power: int = 90  # uint8 power threshold (power / 255)
    min_range_m: float = 4.0
    voxel_m: float = 0.4
    gates_m: tuple[float, ...] = (4.0, 2.0, 1.0, 0.5)  # correspondence gates, coarse to fine
    iters_per_gate: int = 12
    cauchy_m: float = 0.3
    deskew_rounds: int = 2  # registrations with motion compensation after the first
    min_points: int = 20
    # coarse global alignment (phase correlation of rasterised points over a yaw search), so
    # that ICP does not stall at identity in along-track degenerate streets
    coarse_yaw_deg: float = 8.0
    coarse_yaw_step_deg: float = 2.0
    coarse_res_m: float = 0.5
    coarse_px: int = 256

    def __post_init__(self) -> None:
        if self.k_strongest < 1 or not 0 <= self.min_power <= 255 or self.voxel_m <= 0:
            raise ValueError(f"IcpConfig: need k_strongest >= 1, min_power in [0, 255], "
                             f"voxel_m > 0; got {self.k_strongest}, {self.min_power}, "
                             f"{self.voxel_m}")
        if not self.gates_m or any(g <= 0 for g in self.gates_m):
            raise ValueError(f"IcpConfig.gates_m must be positive distances [m], got "
                             f"{self.gates_m}")


@dataclass(frozen=True, eq=False)
class RadarPoints:
    """Points of one scan in its radar frame: ``xy (N, 2)`` [m], ``dt_s (N,)`` azimuth time minus
    scan stamp [s], ``power (N,)`` [0, 1]."""

    xy: np.ndarray
    dt_s: np.ndarray
    power: np.ndarray


def se2(x: float, y: float, theta: float) -> np.ndarray:
    """3x3 homogeneous SE(2) matrix."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def se2_to_se3(T2: np.ndarray) -> np.ndarray:
    """Planar 3x3 -> 4x4 pose (rotation about z, z translation 0)."""
    T = np.eye(4)
    T[:2, :2] = T2[:2, :2]
    T[:2, 3] = T2[:2, 2]
    return T


def se3_to_se2(T: np.ndarray) -> np.ndarray:
    """4x4 pose -> its planar part (x, y, yaw about z) as 3x3."""
    T = np.asarray(T, float)
    return se2(T[0, 3], T[1, 3], float(np.arctan2(T[1, 0], T[0, 0])))


def extract_points(scan: RadarScan, cfg: IcpConfig = IcpConfig()) -> RadarPoints:
    """k-strongest returns per valid azimuth above ``min_power``, voxel-averaged.

    Raises:
        DataError: the scan has no range bins.
    """
    pts = strongest_returns(scan, cfg.k_strongest, cfg.min_power, cfg.min_range_m)
    xy, dt, pw = pts.xy_m, pts.dt_s, pts.power
    if len(xy) == 0:
        return RadarPoints(np.zeros((0, 2)), np.zeros(0), np.zeros(0))
    # voxel grid: average position, time and power per cell (power-weighted position)
    cells = np.floor(xy / cfg.voxel_m).astype(np.int64)
    _, inv = np.unique(cells, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = inv.max() + 1
    wsum = np.bincount(inv, pw, n)
    out_xy = np.stack([np.bincount(inv, pw * xy[:, 0], n), np.bincount(inv, pw * xy[:, 1], n)], 1)
    out_xy /= wsum[:, None]
    out_dt = np.bincount(inv, pw * dt, n) / wsum
    out_pw = np.bincount(inv, pw, n) / np.bincount(inv, None, n)
    return RadarPoints(out_xy, out_dt, out_pw)


def _weighted_kabsch_2d(src: np.ndarray, dst: np.ndarray, w: np.ndarray) -> np.ndarray:
    """SE(2) (3x3) minimising ``sum w |T src - dst|^2``."""
    wn = w / w.sum()
    mu_s, mu_d = wn @ src, wn @ dst
    a, b = src - mu_s, dst - mu_d
    sxx = np.sum(wn * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    sxy = np.sum(wn * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    theta = np.arctan2(sxy, sxx)
    c, s = np.cos(theta), np.sin(theta)
    t = mu_d - np.array([c * mu_s[0] - s * mu_s[1], s * mu_s[0] + c * mu_s[1]])
    return se2(t[0], t[1], theta)


def icp_2d(src_xy: np.ndarray, dst_xy: np.ndarray, T_init: np.ndarray | None = None,
           cfg: IcpConfig = IcpConfig(), dst_tree: cKDTree | None = None
           ) -> tuple[np.ndarray, float, float]:
    """Point-to-point ICP: SE(2) ``T`` (3, 3) with ``dst ~ T @ src``, the final inlier RMS [m] and
    the fraction of source points within the finest gate.

    Raises:
        DataError: fewer than ``cfg.min_points`` points in either cloud.
    """
    src_xy, dst_xy = np.asarray(src_xy, float), np.asarray(dst_xy, float)
    if len(src_xy) < cfg.min_points or len(dst_xy) < cfg.min_points:
        raise DataError(f"icp_2d: need at least {cfg.min_points} points per scan, got "
                        f"{len(src_xy)} (source) and {len(dst_xy)} (target)")
    tree = cKDTree(dst_xy) if dst_tree is None else dst_tree
    T = np.eye(3) if T_init is None else np.asarray(T_init, float).copy()
    rms = np.inf
    for gate in cfg.gates_m:
        for _ in range(cfg.iters_per_gate):
            moved = src_xy @ T[:2, :2].T + T[:2, 2]
            dist, nn = tree.query(moved, distance_upper_bound=gate)
            ok = np.isfinite(dist)
            if ok.sum() < 3:
                break
            w = 1.0 / (1.0 + (dist[ok] / cfg.cauchy_m) ** 2)
            dT = _weighted_kabsch_2d(moved[ok], dst_xy[nn[ok]], w)
            T = dT @ T
            rms = float(np.sqrt(np.mean(dist[ok] ** 2)))
            if np.hypot(dT[0, 2], dT[1, 2]) < 1e-4 and abs(np.arctan2(dT[1, 0], dT[0, 0])) < 1e-5:
                break
    moved = src_xy @ T[:2, :2].T + T[:2, 2]
    dist, _ = tree.query(moved, distance_upper_bound=cfg.gates_m[-1])
    return T, rms, float(np.mean(np.isfinite(dist)))


def _raster(xy: np.ndarray, weight: np.ndarray, cfg: IcpConfig) -> np.ndarray:
    """Points (N, 2) -> (P, P) float32 grid, axis 0 = x, axis 1 = y, centred on the sensor."""
    P, res = cfg.coarse_px, cfg.coarse_res_m
    idx = np.floor(xy / res + P / 2).astype(np.int64)
    ok = np.all((idx >= 0) & (idx < P), axis=1)
    grid = np.zeros((P, P), np.float32)
    np.add.at(grid, (idx[ok, 0], idx[ok, 1]), weight[ok].astype(np.float32))
    return cv2.GaussianBlur(grid, (0, 0), 1.0)


def coarse_align(points_k: RadarPoints, points_k1: RadarPoints, cfg: IcpConfig = IcpConfig()
                 ) -> np.ndarray:
    """Global initial guess of ``T_k_k1`` (3, 3) by phase correlation over a yaw search.

    For each candidate yaw the rotated points of scan k+1, ``q = R p_k1``, are rasterised;
    scan k's raster is that raster shifted by ``t`` (``p_k = q + t``), which
    ``cv2.phaseCorrelate`` finds; the yaw with the strongest correlation peak wins.
    """
    grid_k = _raster(points_k.xy, points_k.power, cfg)
    window = cv2.createHanningWindow((cfg.coarse_px, cfg.coarse_px), cv2.CV_32F)
    best = (-np.inf, np.eye(3))
    n = int(round(cfg.coarse_yaw_deg / cfg.coarse_yaw_step_deg))
    for yaw in np.deg2rad(np.arange(-n, n + 1) * cfg.coarse_yaw_step_deg):
        R = se2(0.0, 0.0, yaw)[:2, :2]
        grid_q = _raster(points_k1.xy @ R.T, points_k1.power, cfg)
        (shift_y, shift_x), response = cv2.phaseCorrelate(grid_q, grid_k, window)
        if response > best[0]:
            best = (response, se2(shift_x * cfg.coarse_res_m, shift_y * cfg.coarse_res_m, yaw))
    return best[1]


def _deskew(points: RadarPoints, xi_per_s: np.ndarray) -> np.ndarray:
    """Move each point to the scan stamp under constant velocity ``xi = (vx, vy, w)`` [m/s, rad/s].

    The sensor pose at ``dt`` relative to the stamp is ``se2(vx dt, vy dt, w dt)``; a point seen
    then is ``p_stamp = T(dt) p``.
    """
    dt = points.dt_s
    th = xi_per_s[2] * dt
    c, s = np.cos(th), np.sin(th)
    x, y = points.xy[:, 0], points.xy[:, 1]
    return np.stack([c * x - s * y + xi_per_s[0] * dt, s * x + c * y + xi_per_s[1] * dt], axis=1)


def register_scans(scan_k: RadarScan, scan_k1: RadarScan, cfg: IcpConfig = IcpConfig(),
                   T_init: np.ndarray | None = None) -> np.ndarray:
    """``T_k_k1`` (4, 4): pose of radar frame ``k+1`` in frame ``k`` from two polar scans.

    Args:
        T_init: optional initial guess (4, 4), e.g. the previous frame's estimate.
    Raises:
        DataError: too few returns in a scan.
    """
    pk, pk1 = extract_points(scan_k, cfg), extract_points(scan_k1, cfg)
    dt_scan = (scan_k1.t_us - scan_k.t_us) * 1e-6
    if not dt_scan > 0:
        raise DataError(f"register_scans: scan stamps must increase, got {scan_k.t_us} then "
                        f"{scan_k1.t_us} µs")
    # start from the coarse global guess and from T_init (if given); keep the better fit
    tree = cKDTree(pk.xy) if len(pk.xy) else None
    starts = [coarse_align(pk, pk1, cfg)] + ([] if T_init is None else [se3_to_se2(T_init)])
    fits = [icp_2d(pk1.xy, pk.xy, T0, cfg, tree) for T0 in starts]
    T = max(fits, key=lambda fit: fit[2])[0]
    for _ in range(cfg.deskew_rounds):
        xi = np.array([T[0, 2], T[1, 2], np.arctan2(T[1, 0], T[0, 0])]) / dt_scan
        T, _, _ = icp_2d(_deskew(pk1, xi), _deskew(pk, xi), T, cfg)
    return se2_to_se3(T)


def odometry(scans: list[RadarScan], cfg: IcpConfig = IcpConfig()) -> np.ndarray:
    """Relative poses ``T_k_k1`` (N - 1, 4, 4) of consecutive scans, each initialised with the
    previous estimate (constant velocity)."""
    out = np.empty((max(len(scans) - 1, 0), 4, 4))
    T_prev = None
    for k in range(len(scans) - 1):
        out[k] = register_scans(scans[k], scans[k + 1], cfg, T_prev)
        T_prev = out[k]
    return out


def relative_pose_errors(T_est: np.ndarray, T_gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame planar errors of relative poses (N, 4, 4): translation [m] and yaw [deg]."""
    T_est, T_gt = np.asarray(T_est, float), np.asarray(T_gt, float)
    trans = np.linalg.norm(T_est[:, :2, 3] - T_gt[:, :2, 3], axis=1)
    yaw = np.arctan2(T_est[:, 1, 0], T_est[:, 0, 0]) - np.arctan2(T_gt[:, 1, 0], T_gt[:, 0, 0])
    return trans, np.degrees(np.abs(np.angle(np.exp(1j * yaw))))
