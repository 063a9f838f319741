"""Radar-only odometry of a real-radar recording: scans, stamps, nothing else.

A recording read by :mod:`hybrid.data.layouts` (Oxford, MulRan, RADIATE, one Boreas scan)
carries no IMU, camera or calibration. The estimate then rests on the radar alone:

* **front end**, per consecutive pair of scans ``(k, k + 1)``: the yaw of ``T_k_k1`` from the
  two scans alone and the translation of the correlation at that yaw, both on deskewed images
  (:meth:`hybrid.engine.radar_yaw.GyroFreeYaw.measure_motion`: Fourier-Mellin from yaw 0, the
  correlation's shift at that yaw, both scans redrawn with every azimuth moved to its scan's
  stamp at that motion, the yaw again, the shift again). The polar scans are bin-averaged to
  the image's pixel first (:func:`hybrid.data.layouts.base.average_bins`): real bins of
  4-6 cm are 4-6 times finer than the 0.25 m pixels, and a bilinear lookup of single bins keeps
  their speckle.
* **covariance**: fixed per-axis sigmas (:data:`RADAR_ONLY_SIGMAS`) from simulated drives,
  never from a real recording's ground truth.
* **graph**: between factors only (no IMU factor, no GNSS): with one measurement per state
  and nothing else, the smoothed poses are the composed measurements up to the solver's
  tolerance; the graph is run so that a radar-only run has the same two trajectories (and the
  marginal covariances) as every other run.

Poses are the radar's: with no calibration the body frame is the radar frame
(``T_b_r = I``), x forward, y right, z down, the world the first scan's radar frame.

A pair whose scans are further apart than one scan period (MulRan's scans 0, 1, 10) is measured
with its stamps' true ``dt`` (the deskew's velocity is the shift over that ``dt``) and a search
that grows with it (:data:`MAX_SPEED_MPS`); the run names such pairs in one log line.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from graphs.config import GraphConfig, SolverKind
from graphs.types import RelativePoseMeasurement, SmootherResult
from hybrid.bridge import network_to_measurement
from hybrid.constants import GRAVITY_MPS2, US_PER_S
from hybrid.data.layouts.base import RadarRecording, average_bins
from hybrid.data.radar import RadarScan
from hybrid.engine.radar_yaw import GAP_TILT_SIGMA_RAD, GyroFreeYaw
from hybrid.engine.smoothing import smooth_measurements
from hybrid.trajectory import Trajectory

log = logging.getLogger(__name__)

# The shipped model's image (256 px x 0.5 m); GyroFreeYaw reads the polar scans at twice its
# pixels over the same extent (512 px x 0.25 m, the 2.5-64 m ring).
CART_PX, CART_RES_M = 256, 0.5
MAX_SHIFT_M = 12.0  # the shipped model's radar_correlation_max_shift_m: 48 m/s at 4 Hz
MAX_SPEED_MPS = 40.0  # a pair further apart than a period is searched up to this speed x dt
# 1-sigma per axis of a radar-only relative pose [t_x, t_y, t_z m, roll, pitch, yaw rad]:
# t_x, t_y: root of mean^2 + std^2 of the correlation's forward and lateral error on the
#   simulated test drives (docs/BENCHMARKS.md "Radar correlation prior": forward -0.020 / 0.049,
#   lateral -0.032 / 0.019 and -0.025 / 0.026 m);
# yaw: the deskewed radar yaw's per-frame 1-sigma over the simulated roundabout's 10 s gap at
#   512 px x 0.25 m (docs/BENCHMARKS.md "IMU gaps": 0.081 deg; 0.034 deg on the straight);
# t_z, roll, pitch: not seen by a radar; loose (the correlation front end's z, the IMU-gap
#   frames' tilt), the measured values are 0.
RADAR_ONLY_SIGMAS = np.array([0.053, 0.037, 0.5, GAP_TILT_SIGMA_RAD, GAP_TILT_SIGMA_RAD,
                              np.radians(0.081)])


@dataclass(frozen=True)
class PairMotion:
    """One pair's measurement: ``T_k_k1`` planar ``(x, y, yaw)`` [m, rad] and the yaw fit's own
    sigma [rad] (reported, not used: the covariance is :data:`RADAR_ONLY_SIGMAS`)."""

    k: int
    t0_us: int
    t1_us: int
    x_m: float
    y_m: float
    yaw_rad: float
    yaw_fit_sigma_rad: float

    def matrix(self) -> np.ndarray:
        return planar_pose(self.x_m, self.y_m, self.yaw_rad)


@dataclass
class RadarOnlyEstimate:
    """A radar-only run's results: the pairs, the composed and the smoothed trajectories."""

    pairs: list[PairMotion]
    open_loop: Trajectory
    smoothed: Trajectory
    result: SmootherResult
    gaps: list[tuple[int, float]]  # (k, periods) of every pair further apart than a period
    front_end_seconds: float
    graph_seconds: float


def planar_pose(x: float, y: float, yaw: float) -> np.ndarray:
    """(4, 4) the planar pose ``(x, y, yaw)`` about the radar's z."""
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = (x, y)
    return T


def compose(t_us: np.ndarray, relative: list[np.ndarray]) -> Trajectory:
    """The trajectory ``T_0_k`` at stamps ``t_us`` from the relative poses ``T_k_k1``."""
    poses = [np.eye(4)]
    for T in relative:
        poses.append(poses[-1] @ T)
    return Trajectory(np.asarray(t_us, np.int64), np.stack(poses))


class RadarOnlyFrontEnd:
    """:class:`GyroFreeYaw` and the correlation's shift on each pair of polar scans."""

    def __init__(self, px: int = CART_PX, res_m: float = CART_RES_M) -> None:
        self.yaw = GyroFreeYaw(px, res_m, MAX_SHIFT_M)

    def prepare(self, scan: RadarScan) -> RadarScan:
        """The scan with its bins averaged to about the yaw image's pixel."""
        return average_bins(scan, max(1, int(round(self.yaw.res_m / scan.range_res_m))))

    def measure(self, k: int, scan0: RadarScan, scan1: RadarScan, t0_us: int, t1_us: int) -> PairMotion:
        """Pair ``k``: the scans' own stamps give the deskew's ``dt``; ``t0_us``, ``t1_us`` are
        the recording's stamps of the two scans (Oxford names a scan by its first azimuth, the
        scan's stamp is its middle one: the same shift for both, the same motion between)."""
        dt_s = (scan1.t_us - scan0.t_us) / US_PER_S
        shift = max(MAX_SHIFT_M, MAX_SPEED_MPS * dt_s)
        yaw, sigma, t_xy = self.yaw.measure_motion(scan0, scan1, dt_s, max_shift_m=shift)
        return PairMotion(k, int(t0_us), int(t1_us), float(t_xy[0]), float(t_xy[1]), yaw, sigma)


def pair_measurement(motion: PairMotion) -> RelativePoseMeasurement:
    """The graph's between factor of one pair: the radar frame is the body frame, the rotation
    measured (no gyro gives it), planar (z, roll and pitch unseen)."""
    pose = np.array([motion.x_m, motion.y_m, 0.0, 0.0, 0.0, motion.yaw_rad])
    cov = np.diag(RADAR_ONLY_SIGMAS**2)
    return network_to_measurement(pose, cov, np.eye(4), motion.t0_us, motion.t1_us,
                                  i=motion.k, j=motion.k + 1, rotation_measured=True, planar=True)


def scan_gaps(stamps_us: np.ndarray, period_us: float) -> list[tuple[int, float]]:
    """``(k, periods)`` of each pair ``(k, k + 1)`` more than 1.5 scan periods apart."""
    periods = np.diff(np.asarray(stamps_us, np.int64)) / float(period_us)
    return [(int(k), float(p)) for k, p in enumerate(periods) if p > 1.5]


def nominal_period_us(stamps_us: np.ndarray) -> float:
    """The recording's scan period [µs]: its shortest step (a gap is never shorter)."""
    return float(np.min(np.diff(np.asarray(stamps_us, np.int64))))


def estimate_radar_only(rec: RadarRecording, front_end: RadarOnlyFrontEnd | None = None,
                        graph_cfg: GraphConfig | None = None,
                        solver: SolverKind = SolverKind.BATCH) -> RadarOnlyEstimate:
    """Measure every consecutive pair of ``rec``, compose the open loop, smooth the between
    factors (no IMU) with ``solver``. Needs at least two scans (the caller says so otherwise)."""
    front_end = front_end or RadarOnlyFrontEnd()
    stamps = np.asarray(rec.stamps_us, np.int64)
    t_start = time.perf_counter()
    prev = front_end.prepare(rec.load(0))
    pairs: list[PairMotion] = []
    for k in range(len(rec) - 1):
        scan = front_end.prepare(rec.load(k + 1))
        pairs.append(front_end.measure(k, prev, scan, int(stamps[k]), int(stamps[k + 1])))
        log.debug("pair %d: x %.3f m, y %.3f m, yaw %.4f deg", k, pairs[-1].x_m, pairs[-1].y_m,
                  np.degrees(pairs[-1].yaw_rad))
        prev = scan
    front_seconds = time.perf_counter() - t_start
    open_loop = compose(stamps, [p.matrix() for p in pairs])
    result, graph_seconds = smooth_measurements(
        rec.root.name, stamps, [pair_measurement(p) for p in pairs], None, [], np.eye(4),
        graph_cfg or GraphConfig(), GRAVITY_MPS2, solver)
    smoothed = Trajectory(np.asarray(result.t_us, np.int64), result.T_w_b)
    return RadarOnlyEstimate(pairs, open_loop, smoothed, result,
                             scan_gaps(stamps, nominal_period_us(stamps)), front_seconds, graph_seconds)
