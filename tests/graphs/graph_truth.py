"""Perturbed ground truth for the graph tests (test helper, not the project's simulator).

A smooth 3-D curved drive with closed-form derivatives: a circle of radius ``radius_m`` at
``speed_mps`` with a vertical undulation, the body (x right, y forward, z up) heading along the
horizontal velocity, plus small pitch and roll oscillations. IMU readings come from the analytic
derivatives (specific force including gravity, body angular rate) with white noise and a bias
random walk at the configured densities; relative poses are the true ones perturbed with a known
covariance, exactly as the between factor models them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graphs.config import GraphConfig
from graphs.types import GnssFix, ImuSamples, RelativePoseMeasurement
from hybrid.constants import GRAVITY_MPS2
from hybrid.geometry import inverse, make_pose, rot_x, rot_y, rot_z, se3_exp, se3_log

US = 1_000_000


@dataclass(frozen=True)
class Drive:
    """Closed-form curved drive."""

    speed_mps: float = 10.0
    radius_m: float = 100.0
    hill_m: float = 2.0  # vertical undulation amplitude
    hill_rad_s: float = 0.2
    pitch_rad: float = 0.02  # pitch oscillation amplitude (about body x)
    roll_rad: float = 0.015  # roll oscillation amplitude (about body y)
    roll_rad_s: float = 0.5

    def _angles(self, t: float) -> tuple[float, float, float, float, float, float]:
        om = self.speed_mps / self.radius_m
        psi, dpsi = om * t - np.pi / 2, om
        th = self.pitch_rad * np.sin(self.hill_rad_s * t + 0.3)
        dth = self.pitch_rad * self.hill_rad_s * np.cos(self.hill_rad_s * t + 0.3)
        ph = self.roll_rad * np.sin(self.roll_rad_s * t)
        dph = self.roll_rad * self.roll_rad_s * np.cos(self.roll_rad_s * t)
        return psi, dpsi, th, dth, ph, dph

    def pose(self, t: float) -> np.ndarray:
        """(4, 4) T_w_b at time t [s]."""
        om, r = self.speed_mps / self.radius_m, self.radius_m
        p = np.array([r * np.sin(om * t), r * (1 - np.cos(om * t)), self.hill_m * np.sin(self.hill_rad_s * t)])
        psi, _, th, _, ph, _ = self._angles(t)
        return make_pose(rot_z(psi) @ rot_x(th) @ rot_y(ph), p)

    def velocity(self, t: float) -> np.ndarray:
        om, r = self.speed_mps / self.radius_m, self.radius_m
        return np.array([r * om * np.cos(om * t), r * om * np.sin(om * t),
                         self.hill_m * self.hill_rad_s * np.cos(self.hill_rad_s * t)])

    def acceleration(self, t: float) -> np.ndarray:
        om, r = self.speed_mps / self.radius_m, self.radius_m
        return np.array([-r * om**2 * np.sin(om * t), r * om**2 * np.cos(om * t),
                         -self.hill_m * self.hill_rad_s**2 * np.sin(self.hill_rad_s * t)])

    def imu_true(self, t: float, gravity_mps2: float = GRAVITY_MPS2) -> tuple[np.ndarray, np.ndarray]:
        """(acc_b (3,) specific force [m/s^2], omega_b (3,) [rad/s]) at t.

        R = Rz(psi) Rx(th) Ry(ph) => omega_b = (Rx Ry)^T [0,0,dpsi] + Ry^T [dth,0,0] + [0,dph,0];
        f_b = R^T (a_w + [0, 0, g]).
        """
        psi, dpsi, th, dth, ph, dph = self._angles(t)
        Rx, Ry = rot_x(th), rot_y(ph)
        omega = (Rx @ Ry).T @ np.array([0, 0, dpsi]) + Ry.T @ np.array([dth, 0, 0]) + np.array([0, dph, 0])
        R = rot_z(psi) @ Rx @ Ry
        acc = R.T @ (self.acceleration(t) + np.array([0.0, 0.0, gravity_mps2]))
        return acc, omega


@dataclass(frozen=True)
class Truth:
    t_us: np.ndarray  # (N,) states
    T_w_b: np.ndarray  # (N, 4, 4)
    vel_w: np.ndarray  # (N, 3)
    bias: np.ndarray  # (N, 6) true bias at the states
    imu: ImuSamples  # noisy measurements
    rel: list  # RelativePoseMeasurement, perturbed
    cov_rel: np.ndarray  # (6, 6) [rot, trans] covariance of the perturbation


def relative_cov() -> np.ndarray:
    """A correlated (6, 6) [rot, trans] covariance typical of a learned 4 Hz odometry output."""
    sig = np.array([1.5e-3, 1.5e-3, 3e-3, 0.04, 0.08, 0.03])
    corr = np.eye(6)
    corr[2, 3] = corr[3, 2] = 0.3  # yaw <-> lateral
    corr[1, 5] = corr[5, 1] = -0.2  # roll <-> vertical
    return corr * np.outer(sig, sig)


def make_truth(duration_s: float, cfg: GraphConfig, seed: int, state_hz: float = 4.0,
               imu_hz: float = 200.0, drive: Drive = Drive(), rel_scale: float = 1.0,
               gravity_mps2: float = GRAVITY_MPS2, bias0: np.ndarray | None = None,
               rel_cov_scale: float = 1.0) -> Truth:
    """States at ``state_hz``, noisy IMU at ``imu_hz`` (cfg's sigmas), perturbed relative poses.

    ``rel_scale`` scales the true relative translations before perturbing (a systematic
    odometry scale error, not in the covariance); ``rel_cov_scale`` scales the perturbation
    covariance (and the covariance the measurements carry).
    """
    rng = np.random.default_rng(seed)
    n_states = int(round(duration_s * state_hz)) + 1
    t_us = np.round(np.arange(n_states) * US / state_hz).astype(np.int64)
    T = np.array([drive.pose(t / US) for t in t_us])
    vel = np.array([drive.velocity(t / US) for t in t_us])
    # IMU: white noise (discrete std = density / sqrt(dt)) and bias random walk (std rw sqrt(dt)).
    dt = 1.0 / imu_hz
    n_imu = int(round(duration_s * imu_hz)) + 1
    imu_t = np.round(np.arange(n_imu) * US * dt).astype(np.int64)
    if bias0 is None:
        bias0 = rng.normal(0, 1, 6) * np.r_[np.full(3, cfg.prior_acc_bias_sigma_mps2),
                                            np.full(3, cfg.prior_gyro_bias_sigma_rps)]
    rw = np.r_[np.full(3, cfg.accel_bias_random_walk), np.full(3, cfg.gyro_bias_random_walk)]
    bias_path = bias0 + np.cumsum(np.vstack([np.zeros(6), rng.normal(0, 1, (n_imu - 1, 6)) * rw * np.sqrt(dt)]), axis=0)
    acc = np.empty((n_imu, 3))
    omega = np.empty((n_imu, 3))
    for k, t in enumerate(imu_t):
        acc[k], omega[k] = drive.imu_true(t / US, gravity_mps2)
    acc += bias_path[:, :3] + rng.normal(0, cfg.accel_noise_density / np.sqrt(dt), (n_imu, 3))
    omega += bias_path[:, 3:] + rng.normal(0, cfg.gyro_noise_density / np.sqrt(dt), (n_imu, 3))
    imu = ImuSamples(imu_t, acc, omega)
    bias_states = bias_path[np.searchsorted(imu_t, t_us)]
    # Relative poses: T_meas = T_true @ Exp(xi), xi ~ N(0, cov) (the between factor's model).
    cov = relative_cov() * rel_cov_scale
    L = np.linalg.cholesky(cov)
    rel = []
    for k in range(n_states - 1):
        T_true = inverse(T[k]) @ T[k + 1]
        T_true[:3, 3] *= rel_scale
        T_meas = T_true @ se3_exp(L @ rng.normal(0, 1, 6))
        rel.append(RelativePoseMeasurement(int(t_us[k]), int(t_us[k + 1]), T_meas, cov, i=k, j=k + 1))
    return Truth(t_us, T, vel, bias_states, imu, rel, cov)


def gnss_fixes(truth: Truth, rate_hz: float, sigma_m: float, seed: int, offset_s: float = 0.0,
               drive: Drive = Drive(), lever_arm_b: np.ndarray = np.zeros(3)) -> list[GnssFix]:
    """Antenna fixes ``p + R arm + noise`` at ``rate_hz`` starting ``offset_s`` after the first state."""
    rng = np.random.default_rng(seed)
    t0, t1 = truth.t_us[0] / US, truth.t_us[-1] / US
    out = []
    for t in np.arange(t0 + offset_s, t1 + 1e-9, 1.0 / rate_hz):
        T = drive.pose(t)
        pos = T[:3, 3] + T[:3, :3] @ lever_arm_b + rng.normal(0, sigma_m, 3)
        out.append(GnssFix(int(round(t * US)), pos, np.full(3, sigma_m)))
    return out


def perturbed_init(truth: Truth, cfg: GraphConfig, seed: int, use_imu: bool = True):
    """Initial state drawn from the prior around the truth (so priors are consistent)."""
    from graphs.initial_state import InitialState

    rng = np.random.default_rng(seed)
    xi = rng.normal(0, 1, 6) * np.r_[np.full(3, cfg.prior_rot_sigma_rad), np.full(3, cfg.prior_pos_sigma_m)]
    T0 = truth.T_w_b[0] @ se3_exp(xi)
    v0 = truth.vel_w[0] + rng.normal(0, cfg.prior_vel_sigma_mps, 3)
    b0 = truth.bias[0] + rng.normal(0, 1, 6) * np.r_[np.full(3, cfg.prior_acc_bias_sigma_mps2),
                                                     np.full(3, cfg.prior_gyro_bias_sigma_rps)]
    return InitialState.make(int(truth.t_us[0]), T0, v0 if use_imu else None, b0 if use_imu else None)


def pose_errors(T_est: np.ndarray, T_true: np.ndarray) -> np.ndarray:
    """(N, 6) right-perturbation errors ``Log(T_est^-1 T_true)`` in [rot, trans] (GTSAM order)."""
    return np.array([se3_log(inverse(a) @ b) for a, b in zip(T_est, T_true)])
