"""Classical radar ICP: known answers on synthetic points, and the simulator's radar carries motion."""
from __future__ import annotations

import numpy as np
import pytest

from hybrid.baselines.radar_icp import (
    IcpConfig,
    RadarPoints,
    coarse_align,
    icp_2d,
    odometry,
    register_scans,
    relative_pose_errors,
    se2,
)
from hybrid.data.radar import RadarScan
from hybrid.errors import DataError
from hybrid.geometry import inverse
from hybrid.sim.calibration import sim_calibration
from hybrid.sim.config import sensor_rng
from hybrid.sim.motion import Motion
from hybrid.sim.radar import RadarSimulator
from hybrid.sim.sensor_config import RadarSimConfig
from hybrid.sim.weather import weather_params
from hybrid.sim.world import World

# Stated tolerance of the simulated radar + this baseline, clear weather, per 0.25 s frame.
MAX_MEAN_TRANS_ERR_M = 0.3
MAX_MEAN_YAW_ERR_DEG = 0.5
MAX_WEATHER_RATIO = 1.3


def _scene_points(rng: np.random.Generator, n: int = 300) -> np.ndarray:
    """Walls (two long lines, a cross street) and posts, as radar points would sample them."""
    t = rng.uniform(-40, 40, n // 3)
    walls = np.concatenate([np.stack([t, np.full_like(t, -9.0)], 1), np.stack([t, np.full_like(t, 11.0)], 1),
                            np.stack([np.full_like(t, 25.0), t * 0.5], 1)])
    posts = rng.uniform(-40, 40, (40, 2))
    return np.concatenate([walls, posts]) + rng.normal(0, 0.03, (len(walls) + 40, 2))


def test_icp_known_answer():
    rng = np.random.default_rng(0)
    dst = _scene_points(rng)
    T_true = se2(1.2, -0.4, np.deg2rad(2.5))
    src = (dst - T_true[:2, 2]) @ T_true[:2, :2]  # src = T^-1 dst, so dst = T src
    T, rms, inliers = icp_2d(src, dst)
    np.testing.assert_allclose(T, T_true, atol=1e-6)
    assert rms < 1e-6 and inliers == 1.0


def test_coarse_alignment_finds_a_large_step():
    rng = np.random.default_rng(1)
    pk = _scene_points(rng)
    T_true = se2(2.6, 0.3, np.deg2rad(-4.0))
    pk1 = (pk - T_true[:2, 2]) @ T_true[:2, :2]
    ones = np.ones(len(pk))
    T = coarse_align(RadarPoints(pk, 0 * ones, ones), RadarPoints(pk1, 0 * ones, ones))
    assert np.hypot(*(T[:2, 2] - T_true[:2, 2])) < 0.5  # within a raster cell or so
    assert abs(np.arctan2(T[1, 0], T[0, 0]) - np.deg2rad(-4.0)) < np.deg2rad(1.5)


def test_too_few_points():
    with pytest.raises(DataError, match=r"at least 20 points per scan, got 5 \(source\) and 30"):
        icp_2d(np.zeros((5, 2)), np.random.default_rng(0).normal(size=(30, 2)))


def _scan(t_first_us: int, power: np.ndarray) -> RadarScan:
    return RadarScan.from_azimuths(t_first_us + np.arange(400, dtype=np.int64) * 625,
                                   np.arange(400) * 14, power, 0.25)


def test_scans_out_of_order():
    power = np.zeros((400, 100), np.uint8)
    power[:, 60] = 200
    a, b = _scan(2_000_000, power), _scan(1_000_000, power)
    with pytest.raises(DataError, match="scan stamps must increase"):
        register_scans(a, b)


def test_config_is_validated():
    with pytest.raises(ValueError, match="gates_m must be positive"):
        IcpConfig(gates_m=(1.0, -0.5))


@pytest.fixture(scope="module")
def errors_by_weather() -> dict[str, tuple[float, float]]:
    """ICP on 11 consecutive frame pairs of a procedural drive, per weather: mean errors."""
    motion = Motion.procedural(0, 300.0)
    world = World.generate(motion.pose(motion.stamps(5.0)), seed=0)
    calib, _ = sim_calibration(320, 256)
    out = {}
    for name in ("sunny", "snow", "rain", "night"):
        sim = RadarSimulator(world, RadarSimConfig(), weather_params(name), calib.T_applanix_radar)
        rng = sensor_rng(0, "radar")
        t_first = motion.t0_us + 15_000_000 + np.arange(12) * 250_000
        scans = [sim.scan(motion.pose, int(t), rng) for t in t_first]
        T_enu_radar = motion.pose(np.array([s.t_us for s in scans])) @ calib.T_applanix_radar
        gt = inverse(T_enu_radar[:-1]) @ T_enu_radar[1:]
        trans, yaw = relative_pose_errors(odometry(scans), gt)
        assert np.mean(np.linalg.norm(gt[:, :2, 3], axis=1)) > 1.0  # the car really moves
        out[name] = (float(trans.mean()), float(yaw.mean()))
    return out


def test_radar_carries_the_motion_in_clear_weather(errors_by_weather):
    trans, yaw = errors_by_weather["sunny"]
    assert trans < MAX_MEAN_TRANS_ERR_M, errors_by_weather
    assert yaw < MAX_MEAN_YAW_ERR_DEG, errors_by_weather


@pytest.mark.parametrize("name", ["snow", "rain", "night"])
def test_weather_hurts_the_radar_little(errors_by_weather, name):
    clear_t, clear_y = errors_by_weather["sunny"]
    trans, yaw = errors_by_weather[name]
    # ratio with a floor of a tenth of the tolerance, so that sub-centimetre noise cannot fail it
    assert trans <= MAX_WEATHER_RATIO * max(clear_t, 0.1 * MAX_MEAN_TRANS_ERR_M), errors_by_weather
    assert yaw <= MAX_WEATHER_RATIO * max(clear_y, 0.1 * MAX_MEAN_YAW_ERR_DEG), errors_by_weather
