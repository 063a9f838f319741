"""KISS-ICP as a front end: each polar scan's strongest returns registered to KISS-ICP's local
map (:class:`hybrid.baselines.kiss_icp.KissRadarOdometry`, per-azimuth deskew); the relative
pose of a frame is the one between its two scans' registered poses. After a gap the odometry
restarts at the frame's first scan (its map would be stale). Needs the ``kiss`` extra.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from hybrid.baselines.kiss_icp import KissIcpConfig, KissRadarOdometry, require_kiss_icp
from hybrid.data.imu import ImuData
from hybrid.engine.front_end import FrontEndOutput, pose_frame_output
from hybrid.engine.messages import check_polar_radar
from hybrid.geometry import inverse

NAME = "kiss-icp"
MEASURES = {"rotation_measured": True, "planar": True}
# 1-sigma of a KISS-ICP relative pose [t(3) m, r(3) rad], fitted on the validation split of
# configs/sim/default.yaml (6 of its 8 drives, 2884 frames; benchmarks/calibrate_covariance.py
# baseline:kiss-icp --no-inflation: x 0.26, y 0.16, yaw 0.22 times the earlier 0.3 m / 0.5 deg;
# its tails are heavy: per-frame NEES/dof mean 98, median 3.8). z, roll and pitch unobserved by a
# planar radar.
KISS_ICP_SIGMAS = np.array([0.077, 0.049, 0.5, np.radians(1.0), np.radians(1.0), np.radians(0.11)])


class KissIcpFrontEnd:
    """See the module docstring; the extrinsics as :class:`~hybrid.front_ends.radar_icp.RadarIcpFrontEnd`'s."""

    name = NAME
    uses_camera = False
    measures = MEASURES

    def __init__(self, T_b_r: np.ndarray, T_b_pose: np.ndarray, cfg: KissIcpConfig = KissIcpConfig()) -> None:
        self.T_b_r, self.T_b_pose = T_b_r, T_b_pose
        self._odometry = KissRadarOdometry(cfg)
        self._cov = np.diag(KISS_ICP_SIGMAS**2)
        self._poses: dict[int, np.ndarray] = {}  # registered pose by scan stamp

    def prepare_radar(self, t_us: int, scan: Any) -> Any:
        return check_polar_radar(t_us, scan, NAME)

    def run(self, iv: Any, imu: ImuData, cameras: tuple[Any, Any]) -> FrontEndOutput:
        if iv.t0_us not in self._poses:  # the first frame, or the first after a gap
            self._odometry.reset()
            self._poses = {iv.t0_us: self._odometry.register(iv.radar0)}
        self._poses[iv.t1_us] = self._odometry.register(iv.radar1)
        T = inverse(self._poses.pop(iv.t0_us)) @ self._poses[iv.t1_us]
        pose, cov = pose_frame_output(T, self._cov, self.T_b_r, self.T_b_pose)
        return pose, cov, False, {}

    def reset(self) -> None:
        self._poses = {}

    def forget_state(self) -> None:
        self._poses = {}


def make(cfg: Any, calib: Any) -> KissIcpFrontEnd:
    from hybrid.engine.smoothing import pose_frame_extrinsic

    return KissIcpFrontEnd(np.asarray(calib.T_applanix_radar, float),
                           pose_frame_extrinsic(calib, cfg.data))


def check(cfg: Any) -> None:
    """A one-line ConfigError without the ``kiss`` extra (before any work)."""
    require_kiss_icp()
