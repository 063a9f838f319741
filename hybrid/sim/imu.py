"""Simulated 200 Hz IMU: ``imu_raw.csv`` (raw IMU frame, gravity included) and ``imu.csv``.

Truth comes from the analytic derivatives of :class:`~hybrid.sim.motion.Motion`; errors follow the
standard continuous-time MEMS model, discretised at the sample period ``dt``::

    omega_meas = omega_true + b_g + n_g,   n_g ~ N(0, (N_g^2 / dt) I),   b_g' = w_bg (RW)
    f_meas     = f_true     + b_a + n_a,   n_a ~ N(0, (N_a^2 / dt) I),   b_a' = w_ba (RW)

with noise densities ``N`` [unit/sqrt(Hz)] and bias random walks of density ``K``
[unit/s/sqrt(Hz) = unit per sqrt(s)]: ``b[k+1] = b[k] + K sqrt(dt) w``. The errors are drawn once,
in the raw IMU frame; ``imu.csv`` is the same noisy measurement rotated into the Applanix frame
with gravity removed (``acc_b = f_b - R_enu_b^T g_up``, as Boreas' post-processed file), so both
files carry the same noise realisation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid.constants import GRAVITY_MPS2
from hybrid.data.calib import Calibration
from hybrid.data.imu import ImuData, ImuFrame
from hybrid.sim.config import ImuNoiseConfig
from hybrid.sim.motion import Motion

_DEG = np.pi / 180.0
_MICRO_G = 1e-6 * GRAVITY_MPS2  # [m/s^2]
_MILLI_G = 1e-3 * GRAVITY_MPS2  # [m/s^2]


@dataclass(frozen=True)
class ImuDiscreteSigmas:
    """Per-sample sigmas in SI units at one sample rate (the single datasheet -> SI conversion)."""

    gyro_white_rad_s: float
    gyro_bias_init_rad_s: float
    gyro_bias_step_rad_s: float
    accel_white_mps2: float
    accel_bias_init_mps2: float
    accel_bias_step_mps2: float

    @classmethod
    def from_config(cls, cfg: ImuNoiseConfig, rate_hz: float) -> "ImuDiscreteSigmas":
        dt = 1.0 / rate_hz
        return cls(
            gyro_white_rad_s=cfg.gyro_noise_density_dps_rthz * _DEG / np.sqrt(dt),
            gyro_bias_init_rad_s=cfg.gyro_bias_init_dps * _DEG,
            gyro_bias_step_rad_s=cfg.gyro_bias_rw_dps_rts * _DEG * np.sqrt(dt),
            accel_white_mps2=cfg.accel_noise_density_ug_rthz * _MICRO_G / np.sqrt(dt),
            accel_bias_init_mps2=cfg.accel_bias_init_mg * _MILLI_G,
            accel_bias_step_mps2=cfg.accel_bias_rw_mps2_rts * np.sqrt(dt),
        )


@dataclass(frozen=True)
class SimulatedImu:
    """Both IMU files of a sequence plus the true biases (raw IMU frame), for tests/analysis."""

    raw: ImuData  # ImuFrame.IMU, gravity included -> imu_raw.csv
    applanix: ImuData  # ImuFrame.APPLANIX, gravity removed -> imu.csv
    gyro_bias_imu: np.ndarray  # (N, 3) [rad/s]
    accel_bias_imu: np.ndarray  # (N, 3) [m/s^2]


def _bias_walk(rng: np.random.Generator, n: int, init_sigma: float, step_sigma: float) -> np.ndarray:
    b0 = rng.normal(0.0, 1.0, 3) * init_sigma
    steps = rng.normal(0.0, 1.0, (n, 3)) * step_sigma
    steps[0] = 0.0
    return b0 + np.cumsum(steps, axis=0)


def simulate_imu(motion: Motion, calib: Calibration, cfg: ImuNoiseConfig, t_us: np.ndarray,
                 rng: np.random.Generator, rate_hz: float) -> SimulatedImu:
    """IMU samples at stamps ``t_us`` (N,) int64 [us] (nominal rate ``rate_hz`` for the noise).

    The raw IMU sits at ``calib.T_applanix_imu`` (its translation is the lever arm; the specific
    force there includes the Euler and centripetal terms). ``imu.csv`` reports the Applanix
    origin, as Boreas' post-processed solution does.
    """
    t_us = np.asarray(t_us, dtype=np.int64)
    n = len(t_us)
    T_b_imu = np.asarray(calib.T_applanix_imu)
    R_b_imu, r_b_imu = T_b_imu[:3, :3], T_b_imu[:3, 3]
    sig = ImuDiscreteSigmas.from_config(cfg, rate_hz)

    # Truth in the body frame, at the Applanix origin and at the IMU.
    omega_b = motion.omega_b(t_us)
    f_b_origin = motion.specific_force_b(t_us)
    f_b_imu = motion.specific_force_b(t_us, r_b_imu)

    # Errors in the raw IMU frame. Draw order is fixed: gyro bias, gyro white, accel bias, accel.
    b_g = _bias_walk(rng, n, sig.gyro_bias_init_rad_s, sig.gyro_bias_step_rad_s)
    n_g = rng.normal(0.0, 1.0, (n, 3)) * sig.gyro_white_rad_s
    b_a = _bias_walk(rng, n, sig.accel_bias_init_mps2, sig.accel_bias_step_mps2)
    n_a = rng.normal(0.0, 1.0, (n, 3)) * sig.accel_white_mps2
    err_g, err_a = b_g + n_g, b_a + n_a

    # v_imu = R_b_imu^T v_b (row vectors: v_b @ R_b_imu)
    omega_imu = omega_b @ R_b_imu + err_g
    f_imu = f_b_imu @ R_b_imu + err_a
    raw = ImuData(t_us, omega_imu, f_imu, ImuFrame.IMU, gravity_included=True)

    # Applanix frame at its origin, gravity removed: same error realisation, rotated.
    R_enu_b = motion.rotation(t_us)
    g_up_b = GRAVITY_MPS2 * R_enu_b[:, 2, :]  # R_enu_b^T (0, 0, g) = g * (row 2 of R_enu_b)
    omega_app = omega_b + err_g @ R_b_imu.T
    acc_app = f_b_origin - g_up_b + err_a @ R_b_imu.T
    app = ImuData(t_us, omega_app, acc_app, ImuFrame.APPLANIX, gravity_included=False)
    return SimulatedImu(raw, app, b_g, b_a)
