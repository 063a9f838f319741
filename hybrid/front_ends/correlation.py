"""The correlation prior alone as a front end: the rotation of the integrated gyro, the
translation of the two cartesian scans' dense cross-correlation at the gyro's yaw
(:func:`network.radar_correlation.model_correlation`, with the model settings of the config),
no network. The rotation is the gyro's (``rotation_measured`` False: the graph takes it from
the IMU factor, not twice), and a radar sees its plane only (``planar``).
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch

from hybrid.data.imu import ImuData, resample_imu
from hybrid.engine.front_end import FrontEndOutput, frame_dt_s, pose_frame_output
from hybrid.engine.messages import cartesian_radar
from hybrid.geometry import vec_to_pose
from network.prior import gyro_rotation_prior
from network.radar_correlation import model_correlation

NAME = "correlation"
MEASURES = {"rotation_measured": False, "planar": True}
# 1-sigma of a correlation-prior relative pose [t(3) m, r(3) rad]: for now radar ICP's (0.3 m
# in x/y, 0.5 deg; z, roll and pitch unobserved; the rotation is the gyro's and the graph leaves
# it to the IMU factor). Not fitted yet (hybrid evaluate's open-loop NEES shows how far off).
CORRELATION_SIGMAS = np.array([0.3, 0.3, 0.5, np.radians(1.0), np.radians(1.0), np.radians(0.5)])


class CorrelationFrontEnd:
    """See the module docstring. ``model_cfg``: the correlation's settings (image size,
    ``radar_max_range_m``, ``radar_correlation_max_shift_m``); ``data_cfg``: the cartesian
    image and IMU samples per frame; extrinsics as the scan matchers'."""

    name = NAME
    uses_camera = False
    measures = MEASURES

    def __init__(self, model_cfg: Any, data_cfg: Any, T_b_r: np.ndarray, T_b_pose: np.ndarray) -> None:
        self.model_cfg, self.data_cfg = model_cfg, data_cfg
        self.T_b_r, self.T_b_pose = T_b_r, T_b_pose
        self._R_radar_body = torch.from_numpy(np.ascontiguousarray(T_b_r[:3, :3].T, np.float32))
        self._cov = np.diag(CORRELATION_SIGMAS**2)

    def prepare_radar(self, t_us: int, scan: Any) -> np.ndarray:
        return cartesian_radar(t_us, scan, self.data_cfg.radar_cart_px, self.data_cfg.radar_cart_res_m)

    def run(self, iv: Any, imu: ImuData, cameras: tuple[Any, Any]) -> FrontEndOutput:
        samples = resample_imu(imu, iv.t0_us, iv.t1_us, self.data_cfg.imu_samples).astype(np.float32)
        with torch.no_grad():  # rotation of the radar frame from the gyro, then the shift at its yaw
            rpy = gyro_rotation_prior(torch.from_numpy(samples)[None, None],
                                      torch.tensor([[frame_dt_s(iv)]]), self._R_radar_body)[0, 0]
            fit = model_correlation(self.model_cfg, torch.from_numpy(iv.radar0)[None],
                                    torch.from_numpy(iv.radar1)[None], rpy[2:3])
        t = fit.translation[0].double().numpy()
        r = rpy.double().numpy()
        T = vec_to_pose(np.array([t[0], t[1], 0.0, r[0], r[1], r[2]]))
        pose, cov = pose_frame_output(T, self._cov, self.T_b_r, self.T_b_pose)
        return pose, cov, False, {}

    def reset(self) -> None:
        """Nothing is carried between frames."""

    def forget_state(self) -> None:
        """Nothing is carried between frames."""


def make(cfg: Any, calib: Any) -> CorrelationFrontEnd:
    from hybrid.engine.smoothing import pose_frame_extrinsic

    return CorrelationFrontEnd(cfg.model, cfg.data, np.asarray(calib.T_applanix_radar, float),
                               pose_frame_extrinsic(calib, cfg.data))
