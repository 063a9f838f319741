"""Simulated IMU: a perfect IMU integrates to the ground truth; noise has the datasheet sigmas."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hybrid.constants import GRAVITY_MPS2, IMU_HZ
from hybrid.data.calib import DEFAULT_T_APPLANIX_IMU
from hybrid.data.imu import ImuFrame, read_imu_csv, slice_imu
from hybrid.data.sequence import BoreasSequence
from hybrid.geometry import inverse, rotation_angle, so3_exp
from hybrid.sim.calibration import sim_calibration
from hybrid.sim.config import ImuNoiseConfig, sensor_rng
from hybrid.sim.imu import simulate_imu
from hybrid.sim.motion import Motion

G_ENU = np.array([0.0, 0.0, -GRAVITY_MPS2])


def _integrate(imu, t_a: int, t_b: int, T_a: np.ndarray, v_a: np.ndarray) -> np.ndarray:
    """Strapdown integration of body-frame samples over [t_a, t_b]: rotation by the midpoint
    rate, position/velocity exact for acceleration linear in time between samples."""
    s = slice_imu(imu, t_a, t_b)
    R, p, v = T_a[:3, :3].copy(), T_a[:3, 3].copy(), v_a.copy()
    for i in range(len(s.t_us) - 1):
        dt = (s.t_us[i + 1] - s.t_us[i]) * 1e-6
        R1 = R @ so3_exp(0.5 * (s.omega[i] + s.omega[i + 1]) * dt)
        a0, a1 = R @ s.acc[i] + G_ENU, R1 @ s.acc[i + 1] + G_ENU
        p = p + v * dt + dt * dt / 6.0 * (2.0 * a0 + a1)
        v = v + 0.5 * dt * (a0 + a1)
        R = R1
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def test_noiseless_imu_reproduces_relative_poses_between_radar_scans(noiseless_seq):
    seq = BoreasSequence(noiseless_seq)
    imu = seq.imu_body()  # imu_raw.csv rotated by calib/T_applanix_imu, gravity included
    assert imu.gravity_included
    radar, gt = seq.poses("radar"), seq.poses("applanix")
    T_enu_app = radar.T_enu_sensor @ inverse(seq.calib.T_applanix_radar)
    assert len(radar) >= 25
    worst_t, worst_r = 0.0, 0.0
    for k in range(len(radar) - 1):
        t_a, t_b = int(radar.t_us[k]), int(radar.t_us[k + 1])
        v_a = np.array([np.interp(t_a, gt.t_us, gt.vel_enu[:, i]) for i in range(3)])
        T_pred = _integrate(imu, t_a, t_b, T_enu_app[k], v_a)
        err = inverse(inverse(T_enu_app[k]) @ T_enu_app[k + 1]) @ (inverse(T_enu_app[k]) @ T_pred)
        worst_t = max(worst_t, float(np.linalg.norm(err[:3, 3])))
        worst_r = max(worst_r, float(np.degrees(rotation_angle(err[:3, :3]))))
    assert worst_t < 0.01  # 1 cm
    assert worst_r < 0.01  # 0.01 deg
    # The drive really turns, so the test exercises the rotation terms.
    yaw = np.degrees(rotation_angle(inverse(T_enu_app[0])[:3, :3] @ T_enu_app[-1][:3, :3]))
    assert yaw > 45.0


def test_imu_csv_is_the_raw_measurement_in_applanix_without_gravity(noiseless_seq, tiny_seq):
    for root in (noiseless_seq, tiny_seq):
        seq = BoreasSequence(root)
        raw = read_imu_csv(root / "applanix" / "imu_raw.csv", ImuFrame.IMU, True)
        app = read_imu_csv(root / "applanix" / "imu.csv", ImuFrame.APPLANIX, False)
        np.testing.assert_array_equal(raw.t_us, app.t_us)
        gt = seq.poses("applanix")
        assert np.array_equal(gt.t_us, raw.t_us)  # same 200 Hz grid, no gaps here
        R_b_imu = seq.calib.T_applanix_imu[:3, :3]
        g_up_b = GRAVITY_MPS2 * gt.T_enu_sensor[:, 2, :3]
        np.testing.assert_allclose(raw.acc @ R_b_imu.T - g_up_b, app.acc, atol=1e-9)
        np.testing.assert_allclose(raw.omega @ R_b_imu.T, app.omega, atol=1e-12)


def test_gravity_at_rest_in_the_raw_frame():
    m = Motion.procedural(seed=2, length_m=100.0)  # starts at rest, level
    calib, _ = sim_calibration(320, 256)
    sim = simulate_imu(m, calib, ImuNoiseConfig.noiseless(), np.array([m.t0_us]),
                       sensor_rng(0, "imu"), IMU_HZ)
    # Raw IMU frame is x back, y left, z down: gravity reaction reads -g on z.
    np.testing.assert_allclose(sim.raw.acc[0], [0.0, 0.0, -GRAVITY_MPS2], atol=0.01)
    np.testing.assert_allclose(sim.applanix.acc[0], [0.0, 0.0, 0.0], atol=0.01)


@pytest.fixture(scope="module")
def noisy():
    m = Motion.procedural(seed=3, length_m=300.0)
    calib, _ = sim_calibration(320, 256)
    t = m.stamps(IMU_HZ)
    cfg = ImuNoiseConfig()
    clean = simulate_imu(m, calib, ImuNoiseConfig.noiseless(), t, sensor_rng(1, "imu"), IMU_HZ)
    sim = simulate_imu(m, calib, cfg, t, sensor_rng(1, "imu"), IMU_HZ)
    return cfg, clean, sim


def test_white_noise_matches_the_noise_density(noisy):
    cfg, clean, sim = noisy
    err_g = sim.raw.omega - clean.raw.omega - sim.gyro_bias_imu
    err_a = sim.raw.acc - clean.raw.acc - sim.accel_bias_imu
    assert len(err_g) > 5000
    sigma_g = cfg.gyro_noise_density_dps_rthz * np.pi / 180 * np.sqrt(IMU_HZ)  # [rad/s]
    sigma_a = cfg.accel_noise_density_ug_rthz * 1e-6 * GRAVITY_MPS2 * np.sqrt(IMU_HZ)
    np.testing.assert_allclose(err_g.std(axis=0), sigma_g, rtol=0.05)
    np.testing.assert_allclose(err_a.std(axis=0), sigma_a, rtol=0.05)


def test_bias_random_walk_matches_its_density(noisy):
    cfg, _, sim = noisy
    step_g = np.diff(sim.gyro_bias_imu, axis=0).std(axis=0)
    step_a = np.diff(sim.accel_bias_imu, axis=0).std(axis=0)
    dt = 1.0 / IMU_HZ
    np.testing.assert_allclose(step_g, cfg.gyro_bias_rw_dps_rts * np.pi / 180 * np.sqrt(dt), rtol=0.05)
    np.testing.assert_allclose(step_a, cfg.accel_bias_rw_mps2_rts * np.sqrt(dt), rtol=0.05)


def test_lever_arm_of_the_imu_adds_rotation_terms():
    m = Motion.procedural(seed=4, length_m=200.0)
    calib, _ = sim_calibration(320, 256)
    T = DEFAULT_T_APPLANIX_IMU.copy()
    T[:3, 3] = [0.0, 1.5, 0.0]
    moved = dataclasses.replace(calib, T_applanix_imu=T)
    t = m.stamps(IMU_HZ)
    a = simulate_imu(m, calib, ImuNoiseConfig.noiseless(), t, sensor_rng(0, "imu"), IMU_HZ)
    b = simulate_imu(m, moved, ImuNoiseConfig.noiseless(), t, sensor_rng(0, "imu"), IMU_HZ)
    R_b_imu = T[:3, :3]
    w = m.omega_b(t)
    centripetal = np.cross(w, np.cross(w, T[:3, 3])) + np.cross(m.angular_acceleration_b(t), T[:3, 3])
    np.testing.assert_allclose((b.raw.acc - a.raw.acc) @ R_b_imu.T, centripetal, atol=1e-9)
    np.testing.assert_array_equal(a.applanix.acc, b.applanix.acc)  # imu.csv: Applanix origin
