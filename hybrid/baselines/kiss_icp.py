"""KISS-ICP (the ``kiss-icp`` package, Vizzo et al. 2023) as a radar odometry baseline.

KISS-ICP registers each scan to a local voxel map with point-to-point ICP, an adaptive
correspondence threshold and a constant-velocity prediction. It is a lidar method; for the
Navtech radar it runs on a sparse point cloud made from each scan:

1. :func:`scan_points`: in every valid azimuth, the ``k`` strongest bins with power above
   ``min_power`` and range in ``[min_range_m, max_range_m]``, as radar-frame points
   ``(r cos a, r sin a, 0)`` with ``r = b * res + RADAR_RANGE_OFFSET_M`` (ARCHITECTURE.md), each
   carrying the stamp of its azimuth.
2. Per-azimuth deskew, by the package: ``KissICP.register_frame(points, stamps)`` rescales the
   stamps of a cloud to [0, 1] (first to last azimuth) and, under its constant-velocity model,
   moves every point to the time of the last azimuth, ``p* = Exp((s_i - 1) log(dT)) p_i`` with
   ``dT`` the last frame-to-frame motion. That assumes a cloud spans one frame period, as one
   revolution of a 4 Hz Navtech does (399/400 of it).
3. The registered pose is the one at the scan's last azimuth; :func:`pose_at_stamp` moves it back
   to the scan stamp ``t_us`` (the stamp of the ground truth and of the other estimators) along
   the velocity just estimated, ``T(t_us) = T(t_last) Exp(-(t_last - t_us) xi)``.

:func:`relative_poses` gives ``T_k_k1`` (N, 4, 4) for estimation frames (consecutive scans); the
odometry restarts after a frame that follows a gap (its local map would be stale).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol, Sequence

import numpy as np

from hybrid.baselines.returns import strongest_returns
from hybrid.data.radar import RadarScan
from hybrid.errors import DataError
from hybrid.extras import require_extra
from hybrid.geometry import inverse, se3_exp, se3_log



@dataclass(frozen=True)
class KissIcpConfig:
    """Point extraction and KISS-ICP settings for the Navtech radar."""

    k_strongest: int = 8  # returns kept per azimuth
    min_power: int = 71  # uint8 power threshold: keep power > 70/255
    min_range_m: float = 2.5
    max_range_m: float = 68.0
    voxel_m: float = 0.75  # KISS-ICP mapping.voxel_size
    deskew: bool = True  # per-azimuth motion compensation (KISS-ICP's, module doc)
    max_points_per_voxel: int = 20  # KISS-ICP default
    initial_threshold_m: float = 2.0  # KISS-ICP default adaptive-threshold start
    min_motion_m: float = 0.1  # KISS-ICP default: smaller model deviations do not update sigma
    max_threads: int = 1  # one core, as the other baselines

    def __post_init__(self) -> None:
        if self.k_strongest < 1 or not 0 <= self.min_power <= 255:
            raise ValueError(f"KissIcpConfig: need k_strongest >= 1 and min_power in [0, 255], "
                             f"got {self.k_strongest}, {self.min_power}")
        if not 0 <= self.min_range_m < self.max_range_m or self.voxel_m <= 0:
            raise ValueError(f"KissIcpConfig: need 0 <= min_range_m < max_range_m and voxel_m > 0, "
                             f"got {self.min_range_m}, {self.max_range_m}, {self.voxel_m} m")


def require_kiss_icp():
    """The ``kiss_icp`` package, or a one-line :class:`ConfigError` saying how to install it."""
    return require_extra(("kiss_icp", "kiss_icp.kiss_icp", "kiss_icp.config"), "baseline:kiss-icp",
                         "kiss", "kiss-icp")


@dataclass(frozen=True, eq=False)
class ScanPoints:
    """Points of one scan in its radar frame: ``xyz (N, 3)`` [m] (z = 0) and ``dt_s (N,)``, the
    stamp of each point's azimuth minus the scan stamp [s]."""

    xyz: np.ndarray
    dt_s: np.ndarray


def scan_points(scan: RadarScan, cfg: KissIcpConfig = KissIcpConfig()) -> ScanPoints:
    """The ``k`` strongest returns per valid azimuth above ``min_power`` within the range gate.

    Raises:
        DataError: the scan has no range bins.
    """
    pts = strongest_returns(scan, cfg.k_strongest, cfg.min_power, cfg.min_range_m, cfg.max_range_m)
    xyz = np.concatenate([pts.xy_m, np.zeros((len(pts.xy_m), 1))], axis=1)
    return ScanPoints(xyz, pts.dt_s)


def pose_at_stamp(T_map_last: np.ndarray, last_delta: np.ndarray, frame_dt_s: float,
                  lead_s: float) -> np.ndarray:
    """Pose ``(4, 4)`` at ``lead_s`` [s] before the pose ``T_map_last``, under the constant
    velocity of ``last_delta`` (the motion over the last ``frame_dt_s`` [s]):
    ``T_map_last Exp(-lead_s log(last_delta) / frame_dt_s)``."""
    if frame_dt_s <= 0 or lead_s == 0:
        return np.asarray(T_map_last, float).copy()
    return np.asarray(T_map_last, float) @ se3_exp(-lead_s * se3_log(last_delta) / frame_dt_s)


class KissRadarOdometry:
    """KISS-ICP on radar scans, one scan after the other (``register`` is the online step)."""

    def __init__(self, cfg: KissIcpConfig = KissIcpConfig()) -> None:
        kiss_icp = require_kiss_icp()
        self.cfg = cfg
        settings = kiss_icp.config.KISSConfig()
        settings.data.min_range = cfg.min_range_m
        settings.data.max_range = cfg.max_range_m
        settings.data.deskew = cfg.deskew
        settings.mapping.voxel_size = cfg.voxel_m
        settings.mapping.max_points_per_voxel = cfg.max_points_per_voxel
        settings.adaptive_threshold.initial_threshold = cfg.initial_threshold_m
        settings.adaptive_threshold.min_motion_th = cfg.min_motion_m
        settings.registration.max_num_threads = cfg.max_threads
        self._settings = settings
        self._make = kiss_icp.kiss_icp.KissICP
        self.reset()

    def reset(self) -> None:
        """Forget the map and the motion: the next scan defines the origin."""
        self._kiss = self._make(self._settings)
        self._last_t_us: int | None = None
        self._last_dt_s = 0.0

    def register(self, scan: RadarScan) -> np.ndarray:
        """Pose ``(4, 4)`` of ``scan``'s radar frame at its stamp ``t_us``, in the radar frame of
        the first scan (at its stamp).

        Raises:
            DataError: scan stamps do not increase.
        """
        if self._last_t_us is not None and scan.t_us <= self._last_t_us:
            raise DataError(f"kiss-icp: radar scan stamps must increase, got {self._last_t_us} "
                            f"then {scan.t_us} µs")
        pts = scan_points(scan, self.cfg)
        self._kiss.register_frame(np.ascontiguousarray(pts.xyz, np.float64), pts.dt_s)
        if self._last_t_us is not None:
            self._last_dt_s = (scan.t_us - self._last_t_us) * 1e-6
        self._last_t_us = scan.t_us
        T = np.array(self._kiss.last_pose, dtype=float)
        if not self.cfg.deskew or len(pts.dt_s) == 0:
            return T  # no deskew: the cloud is taken as seen at the stamp
        # the deskewed cloud, and so the pose, is at the last azimuth's time (the first scan,
        # with no motion known yet, is the origin as it is)
        return pose_at_stamp(T, self._kiss.last_delta, self._last_dt_s, float(pts.dt_s.max()))


class FramePair(Protocol):
    """What :func:`relative_poses` needs of an estimation frame (``hybrid.data.frames``): its scan
    index ``k`` (scans k and k+1) and whether it follows a gap."""

    index: int
    follows_gap: bool


def relative_poses(frames: Sequence[FramePair], load_scan: Callable[[int], RadarScan],
                   cfg: KissIcpConfig = KissIcpConfig()) -> np.ndarray:
    """``T_k_k1`` (N, 4, 4), pose of scan k+1's radar frame in scan k's, per frame.

    ``load_scan(i)`` gives scan ``i``; each scan is registered once, in order. After a gap the
    odometry restarts at the frame's first scan.
    """
    odom = KissRadarOdometry(cfg)
    out = np.empty((len(frames), 4, 4))
    poses: dict[int, np.ndarray] = {}
    for n, f in enumerate(frames):
        if f.follows_gap or f.index not in poses:
            odom.reset()
            poses = {f.index: odom.register(load_scan(f.index))}
        poses[f.index + 1] = odom.register(load_scan(f.index + 1))
        out[n] = inverse(poses[f.index]) @ poses[f.index + 1]
        poses.pop(f.index)
    return out
