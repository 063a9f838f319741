"""IMU-only dead reckoning: the trajectory an IMU alone gives from a known initial state.

The IMU (body frame, ``BoreasSequence.imu_body``) is preintegrated between consecutive radar
stamps with GTSAM (``graphs.imu.preintegrate``, the same code the smoother uses) and chained with
``NavState`` prediction, zero bias. The initial pose and velocity are taken from the ground truth
at the first radar stamp — dead reckoning needs them and has no way to observe them — so this
baseline shows pure IMU drift, not initialisation error.
"""
from __future__ import annotations

import gtsam
import numpy as np

from graphs.config import GraphConfig
from graphs.imu import make_bias, make_preintegration_params, preintegrate
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import DataError
from hybrid.geometry import inverse
from hybrid.engine.smoothing import imu_samples
from hybrid.trajectory import Trajectory


def imu_dead_reckoning(sequence: BoreasSequence, t_us: np.ndarray,
                       graph_cfg: GraphConfig | None = None) -> Trajectory:
    """Radar-frame trajectory at stamps ``t_us`` (N,) from the IMU alone."""
    t_us = np.asarray(t_us, dtype=np.int64)
    samples, gravity = imu_samples(sequence)
    params = make_preintegration_params(graph_cfg or GraphConfig(), gravity)
    table = sequence.poses("radar")
    T_b_r = sequence.calib.T_applanix_radar
    T_w_b0 = table.interpolate(t_us[:1])[0] @ inverse(T_b_r)
    # velocity of the body origin = radar velocity (rigid mount, lever-arm term ignored: < 1 cm/s
    # error at the yaw rates of a car, for a ~1 m lever arm)
    k0 = int(np.argmin(np.abs(table.t_us - t_us[0])))
    state = gtsam.NavState(gtsam.Rot3(T_w_b0[:3, :3]), gtsam.Point3(T_w_b0[:3, 3]),
                           np.asarray(table.vel_enu[k0], dtype=float))
    bias = make_bias(np.zeros(6))
    poses = [T_w_b0]
    for t0, t1 in zip(t_us[:-1], t_us[1:]):
        try:
            pim = preintegrate(samples, int(t0), int(t1), bias, params)
        except ValueError as err:
            raise DataError(f"{sequence.name}: IMU dead reckoning: {err}") from err
        state = pim.predict(state, bias)
        poses.append(state.pose().matrix())
    return Trajectory(t_us=t_us, T_world_sensor=np.stack(poses) @ T_b_r)
