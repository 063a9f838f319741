"""Radar ICP as a front end: k-strongest returns + point-to-point ICP on the two polar scans of
each frame (:func:`hybrid.baselines.radar_icp.register_scans`), started from the previous
frame's motion. Planar: x, y and yaw measured; z, roll and pitch left to the IMU by the graph.
"""
from __future__ import annotations

from typing import Any, Optional

import numpy as np

from hybrid.baselines.radar_icp import IcpConfig, register_scans
from hybrid.data.imu import ImuData
from hybrid.engine.front_end import FrontEndOutput, pose_frame_output
from hybrid.engine.messages import check_polar_radar

NAME = "radar-icp"
MEASURES = {"rotation_measured": True, "planar": True}
# 1-sigma of a radar-ICP relative pose [t(3) m, r(3) rad], fitted on the validation split of
# configs/sim/default.yaml (8 drives, 3945 frames; benchmarks/calibrate_covariance.py
# baseline:radar-icp --no-inflation: the robust spread of its errors, x 0.22, y 0.16 and yaw
# 0.24 times the earlier 0.3 m / 0.5 deg). z, roll and pitch are unobserved by a planar radar
# (the graph loosens them, graph.between_sigma_z_m / between_sigma_tilt_rad).
RADAR_ICP_SIGMAS = np.array([0.066, 0.048, 0.5, np.radians(1.0), np.radians(1.0), np.radians(0.12)])


class RadarIcpFrontEnd:
    """See the module docstring. ``T_b_r``: ``T_applanix_radar``; ``T_b_pose``: the pose frame's
    extrinsic (:func:`hybrid.engine.smoothing.pose_frame_extrinsic`)."""

    name = NAME
    uses_camera = False
    measures = MEASURES

    def __init__(self, T_b_r: np.ndarray, T_b_pose: np.ndarray, cfg: IcpConfig = IcpConfig()) -> None:
        self.T_b_r, self.T_b_pose, self.cfg = T_b_r, T_b_pose, cfg
        self._cov = np.diag(RADAR_ICP_SIGMAS**2)
        self.reset()

    def prepare_radar(self, t_us: int, scan: Any) -> Any:
        return check_polar_radar(t_us, scan, NAME)

    def run(self, iv: Any, imu: ImuData, cameras: tuple[Any, Any]) -> FrontEndOutput:
        T = register_scans(iv.radar0, iv.radar1, self.cfg, T_init=self._prev_T)
        self._prev_T = T
        pose, cov = pose_frame_output(T, self._cov, self.T_b_r, self.T_b_pose)
        return pose, cov, False, {}

    def reset(self) -> None:
        self._prev_T: Optional[np.ndarray] = None

    def forget_state(self) -> None:
        """Nothing to forget: the last motion stays the ICP's start after a gap."""


def make(cfg: Any, calib: Any) -> RadarIcpFrontEnd:
    from hybrid.engine.smoothing import pose_frame_extrinsic

    return RadarIcpFrontEnd(np.asarray(calib.T_applanix_radar, float),
                            pose_frame_extrinsic(calib, cfg.data))
