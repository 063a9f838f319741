"""Simulated GNSS: antenna lever arm, white noise, random-walk bias, rate and outages."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hybrid.configio import build_dataclass
from hybrid.data.gnss import read_gnss_csv
from hybrid.errors import ConfigError
from hybrid.sim.config import GnssSimConfig, sensor_rng
from hybrid.sim.gnss import simulate_gnss
from hybrid.sim.motion import Motion


@pytest.fixture(scope="module")
def motion() -> Motion:
    return Motion.procedural(seed=8, length_m=500.0)


def test_fixes_are_the_antenna_at_its_lever_arm(motion):
    cfg = GnssSimConfig(rate_hz=5.0, sigma_horizontal_m=1e-9, sigma_vertical_m=1e-9,
                        bias_rw_m_rts=0.0, lever_arm_b_m=(0.5, -1.0, 1.5))
    fixes = simulate_gnss(motion, cfg, sensor_rng(0, "gnss"))
    np.testing.assert_array_equal(np.diff(fixes.t_us), 200_000)  # 5 Hz
    assert fixes.t_us[0] == motion.t0_us and fixes.t_us[-1] <= motion.t1_us
    T = motion.pose(fixes.t_us)
    expected = T[:, :3, 3] + T[:, :3, :3] @ np.array([0.5, -1.0, 1.5])
    np.testing.assert_allclose(fixes.pos_enu, expected, atol=1e-6)
    assert np.linalg.norm(fixes.pos_enu - T[:, :3, 3], axis=1) == pytest.approx(np.sqrt(3.5))


def test_white_noise_sigmas_and_reported_std(motion):
    cfg = GnssSimConfig(rate_hz=20.0, sigma_horizontal_m=0.7, sigma_vertical_m=1.9,
                        bias_rw_m_rts=0.0, lever_arm_b_m=(0.0, 0.0, 0.0))
    fixes = simulate_gnss(motion, cfg, sensor_rng(1, "gnss"))
    err = fixes.pos_enu - motion.pose(fixes.t_us)[:, :3, 3]
    assert len(err) > 1000
    np.testing.assert_allclose(err.std(axis=0), [0.7, 0.7, 1.9], rtol=0.08)
    np.testing.assert_allclose(np.abs(err.mean(axis=0)), 0.0, atol=0.15)
    np.testing.assert_array_equal(fixes.sigma_enu_m, np.tile([0.7, 0.7, 1.9], (len(err), 1)))


def test_random_walk_bias_grows_with_time(motion):
    cfg = GnssSimConfig(rate_hz=10.0, sigma_horizontal_m=1e-6, sigma_vertical_m=1e-6,
                        bias_rw_m_rts=0.2, lever_arm_b_m=(0.0, 0.0, 0.0))
    fixes = simulate_gnss(motion, cfg, sensor_rng(2, "gnss"))
    bias = fixes.pos_enu - motion.pose(fixes.t_us)[:, :3, 3]
    steps = np.diff(bias, axis=0)
    np.testing.assert_allclose(steps.std(axis=0), 0.2 * np.sqrt(0.1), rtol=0.1)
    assert np.allclose(bias[0], 0.0, atol=1e-5)


def test_outages_remove_fixes_and_keep_the_rest_unchanged(motion):
    base = GnssSimConfig(rate_hz=2.0)
    out = dataclasses.replace(base, outages=((5.0, 12.5), (30.0, 31.0)))
    a = simulate_gnss(motion, base, sensor_rng(3, "gnss"))
    b = simulate_gnss(motion, out, sensor_rng(3, "gnss"))
    t_rel = (b.t_us - motion.t0_us) * 1e-6
    assert not np.any((t_rel >= 5.0) & (t_rel < 12.5)) and not np.any((t_rel >= 30) & (t_rel < 31))
    assert len(a) - len(b) == 15 + 2
    keep = np.isin(a.t_us, b.t_us)
    np.testing.assert_array_equal(a.pos_enu[keep], b.pos_enu)  # same draws outside outages


def test_written_gnss_csv_reads_back(tiny_seq):
    fixes = read_gnss_csv(tiny_seq / "applanix" / "gnss.csv")
    assert len(fixes) >= 4 and np.all(fixes.sigma_enu_m > 0)


def test_bad_outage_interval():
    with pytest.raises(ConfigError, match=r"outages: interval \(5.0, 2.0\) s must have 0 <= start < end"):
        build_dataclass(GnssSimConfig, {"outages": [[5.0, 2.0]]}, "sim.gnss")


def test_zero_sigma_is_rejected():
    with pytest.raises(ConfigError, match="sigma_horizontal_m and sigma_vertical_m must be > 0 m"):
        build_dataclass(GnssSimConfig, {"sigma_vertical_m": 0.0}, "sim.gnss")


def test_non_positive_rate():
    with pytest.raises(ConfigError, match="rate_hz must be > 0 Hz, got -1"):
        build_dataclass(GnssSimConfig, {"rate_hz": -1.0}, "sim.gnss")
