"""graphs/imu.py: parameters and preintegration over exactly [t0, t1]."""
from __future__ import annotations

import gtsam
import numpy as np
import pytest
from graph_truth import Drive

from graphs.config import GraphConfig
from graphs.imu import make_preintegration_params, preintegrate
from graphs.types import ImuSamples
from hybrid.constants import GRAVITY_MPS2, IMU_HZ
from hybrid.geometry import inverse, se3_log

CFG = GraphConfig()


def _samples(t_us: np.ndarray, acc, omega) -> ImuSamples:
    n = t_us.size
    return ImuSamples(t_us, np.broadcast_to(acc, (n, 3)).copy(), np.broadcast_to(omega, (n, 3)).copy())


def test_params_carry_datasheet_sigmas_and_gravity():
    p = make_preintegration_params(CFG, GRAVITY_MPS2)
    np.testing.assert_allclose(p.getAccelerometerCovariance(), CFG.accel_noise_density**2 * np.eye(3))
    np.testing.assert_allclose(p.getGyroscopeCovariance(), CFG.gyro_noise_density**2 * np.eye(3))
    np.testing.assert_allclose(p.getBiasOmegaCovariance(), CFG.gyro_bias_random_walk**2 * np.eye(3))
    np.testing.assert_allclose(p.n_gravity, [0, 0, -GRAVITY_MPS2])


def test_integrated_time_is_exactly_the_interval():
    t = np.arange(0, 400_000, 5000, dtype=np.int64)  # 200 Hz, stamps not aligned with t0/t1
    pim = preintegrate(_samples(t, [0, 0, GRAVITY_MPS2], [0, 0, 0.1]), 12_345, 262_345, np.zeros(6),
                       make_preintegration_params(CFG, GRAVITY_MPS2))
    assert pim.deltaTij() == pytest.approx(0.25, abs=1e-12)
    assert gtsam.Rot3.Logmap(pim.deltaRij())[2] == pytest.approx(0.025, abs=1e-12)


def test_a_ramping_rate_integrates_without_the_hold_lag():
    # omega_z(t) = a t sampled at 200 Hz: the exact yaw over [t0, t1] is a (t1^2 - t0^2) / 2.
    # Holding each sample over the next period would lose a (t1 - t0) dt / 2 (here 1.25e-3 rad).
    a = 2.0  # [rad/s^2]
    t = np.arange(0, 400_000, 5000, dtype=np.int64)
    omega = np.zeros((t.size, 3))
    omega[:, 2] = a * t / 1e6
    samples = ImuSamples(t, np.tile([0.0, 0.0, GRAVITY_MPS2], (t.size, 1)), omega)
    t0, t1 = 12_345, 262_345
    pim = preintegrate(samples, t0, t1, np.zeros(6), make_preintegration_params(CFG, GRAVITY_MPS2))
    exact = a * ((t1 / 1e6) ** 2 - (t0 / 1e6) ** 2) / 2
    assert gtsam.Rot3.Logmap(pim.deltaRij())[2] == pytest.approx(exact, abs=1e-9)


def test_stationary_level_imu_with_gravity_stays_put():
    t = np.arange(0, 5_000_001, 5000, dtype=np.int64)
    pim = preintegrate(_samples(t, [0, 0, GRAVITY_MPS2], [0, 0, 0]), 0, 5_000_000, np.zeros(6),
                       make_preintegration_params(CFG, GRAVITY_MPS2))
    nav = pim.predict(gtsam.NavState(gtsam.Pose3(), np.zeros(3)), gtsam.imuBias.ConstantBias())
    np.testing.assert_allclose(nav.position(), 0.0, atol=1e-9)
    np.testing.assert_allclose(nav.velocity(), 0.0, atol=1e-9)


def test_gravity_removed_data_needs_zero_gravity():
    t = np.arange(0, 1_000_001, 5000, dtype=np.int64)
    samples = _samples(t, [0, 0, 0], [0, 0, 0])
    still = preintegrate(samples, 0, 1_000_000, np.zeros(6), make_preintegration_params(CFG, 0.0))
    nav = still.predict(gtsam.NavState(gtsam.Pose3(), np.zeros(3)), gtsam.imuBias.ConstantBias())
    np.testing.assert_allclose(nav.position(), 0.0, atol=1e-12)
    falls = preintegrate(samples, 0, 1_000_000, np.zeros(6), make_preintegration_params(CFG, GRAVITY_MPS2))
    nav = falls.predict(gtsam.NavState(gtsam.Pose3(), np.zeros(3)), gtsam.imuBias.ConstantBias())
    assert nav.position()[2] == pytest.approx(-GRAVITY_MPS2 / 2, rel=1e-9)  # free fall over 1 s


def test_noise_free_curved_drive_integrates_to_truth():
    drive = Drive()
    t = np.arange(0, 1_000_001, int(1e6 / IMU_HZ), dtype=np.int64)
    acc, omega = zip(*(drive.imu_true(tk / 1e6) for tk in t))
    samples = ImuSamples(t, np.array(acc), np.array(omega))
    pim = preintegrate(samples, 0, 1_000_000, np.zeros(6), make_preintegration_params(CFG, GRAVITY_MPS2))
    nav = pim.predict(gtsam.NavState(gtsam.Pose3(drive.pose(0.0)), drive.velocity(0.0)),
                      gtsam.imuBias.ConstantBias())
    err = se3_log(inverse(nav.pose().matrix()) @ drive.pose(1.0))
    assert np.linalg.norm(err[:3]) < 1e-3  # rad, zero-order hold at 200 Hz
    assert np.linalg.norm(err[3:]) < 0.02  # m after 10 m travelled
    np.testing.assert_allclose(nav.velocity(), drive.velocity(1.0), atol=0.02)


def test_samples_not_covering_the_interval_raise():
    t = np.arange(100_000, 300_000, 5000, dtype=np.int64)
    with pytest.raises(ValueError, match=r"IMU samples span \[100000, 295000\] us"):
        preintegrate(_samples(t, [0, 0, 0], [0, 0, 0]), 0, 250_000, np.zeros(6),
                     make_preintegration_params(CFG, 0.0), max_gap_us=50_000)


def test_gap_inside_the_interval_raises():
    t = np.r_[np.arange(0, 100_000, 5000), np.arange(200_000, 300_000, 5000)].astype(np.int64)
    with pytest.raises(ValueError, match="IMU gap of 105000 us after t=95000 us"):
        preintegrate(_samples(t, [0, 0, 0], [0, 0, 0]), 0, 250_000, np.zeros(6),
                     make_preintegration_params(CFG, 0.0))


def test_empty_interval_raises():
    t = np.arange(0, 300_000, 5000, dtype=np.int64)
    with pytest.raises(ValueError, match="expected t1_us > t0_us"):
        preintegrate(_samples(t, [0, 0, 0], [0, 0, 0]), 50_000, 50_000, np.zeros(6),
                     make_preintegration_params(CFG, 0.0))


def test_negative_gravity_raises():
    with pytest.raises(ValueError, match="gravity_mps2: expected a finite magnitude >= 0"):
        make_preintegration_params(CFG, -9.8)
