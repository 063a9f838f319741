"""The engine's output record: the estimate of one state, as soon as it is available."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np


@dataclass(frozen=True)
class PoseEstimate:
    """The estimate of one state (a radar stamp), as soon as it is available (filtered: the
    smoother's estimate when the state was added; :meth:`Estimator.result` gives the smoothed
    trajectory).

    Attributes:
        t_us: radar stamp [µs].
        T_w_b: (4, 4) body (Applanix) pose in the world frame ``w`` (that of ``T_w_b0``; ENU with GNSS).
        T_w_radar: (4, 4) ``T_w_b @ T_applanix_radar``.
        vel_w: (3,) velocity [m/s] in ``w``.
        bias: (6,) IMU bias ``[acc m/s^2, gyro rad/s]``.
        cov_rot_trans: (6, 6) marginal pose covariance, GTSAM order ``[rot rad, trans m]``, body
            frame (right perturbation ``T_w_b Exp(xi)``); NaN when not computed.
        cov_t_rpy_radar: (6, 6) the same uncertainty as the covariance of the network-order
            vector ``[x, y, z, roll, pitch, yaw]`` of ``T_w_radar`` (first order); NaN when not
            available.
        rel_pose_radar: (6,) network relative pose ``[t, rpy]`` of the frame ending here (frame of
            ``data.pose_frame``), None for the first and IMU-only states.
        rel_cov_t_rpy_radar: (6, 6) its network covariance, same order; None likewise.
        rel_masks: the network's attention masks of that frame ``{name: (D,)}``; None likewise.
        used_radar: the network ran on a radar pair for this interval (False: first state or
            IMU-only propagation over a radar gap).
        used_camera: the network saw a valid camera pair.
        used_imu: the graph has an IMU factor for this interval (False: first state, IMU gap).
        n_gnss: GNSS fixes attached in this interval.
        network_s, graph_s: time spent in the network step and in the graph update [s].
        initial: the first state (the prior at ``T_w_b0``).
        radar_yaw: the rotation of ``rel_pose_radar`` is the radar's own yaw (an IMU gap inside
            the frame, :mod:`hybrid.engine.radar_yaw`), and the graph took it as measured.
    """

    t_us: int
    T_w_b: np.ndarray
    T_w_radar: np.ndarray
    vel_w: np.ndarray
    bias: np.ndarray
    cov_rot_trans: np.ndarray
    cov_t_rpy_radar: np.ndarray
    rel_pose_radar: Optional[np.ndarray] = None
    rel_cov_t_rpy_radar: Optional[np.ndarray] = None
    used_radar: bool = False
    used_camera: bool = False
    used_imu: bool = False
    n_gnss: int = 0
    network_s: float = 0.0
    graph_s: float = 0.0
    initial: bool = False
    rel_masks: Optional[dict[str, np.ndarray]] = None
    radar_yaw: bool = False

    @property
    def imu_only(self) -> bool:
        """The interval ending here was propagated without a network relative pose."""
        return not (self.used_radar or self.initial)
