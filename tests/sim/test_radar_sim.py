"""Radar simulator: known-answer geometry, motion distortion, occlusion, format and weather."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hybrid.constants import RADAR_RANGE_OFFSET_M
from hybrid.data.radar import decode_radar_png, encode_radar_png
from hybrid.errors import SimulationError
from hybrid.geometry import make_pose, rot_z
from hybrid.baselines.radar_icp import extract_points
from hybrid.sim.config import sensor_rng
from hybrid.sim.radar import RadarSimulator
from hybrid.sim.sensor_config import RadarSimConfig
from hybrid.sim.weather import weather_params
from hybrid.sim.world import World

CFG = RadarSimConfig()
T0_US = 1_600_000_000_000_000
ORIGIN = np.array([6.2e5, 4.85e6, 150.0])


def _route(n: int = 120) -> np.ndarray:
    """Straight drive east (Applanix y forward = east)."""
    return np.stack([make_pose(rot_z(-np.pi / 2), ORIGIN + [1.5 * i, 0.0, 0.0]) for i in range(n)])


@pytest.fixture(scope="module")
def world() -> World:
    return World.generate(_route(), seed=3)


def _bare(world: World, **objects) -> World:
    """The world with every object removed, then ``objects`` added (ground and route kept)."""
    empty = dict(fac_p0=np.zeros((0, 2)), fac_p1=np.zeros((0, 2)), fac_z0=np.zeros(0),
                 fac_height=np.zeros(0), fac_tex=np.zeros(0, np.int64), fac_u0=np.zeros(0),
                 fac_refl=np.zeros(0), pole_xy=np.zeros((0, 2)), pole_r=np.zeros(0),
                 pole_z0=np.zeros(0), pole_h=np.zeros(0), tree_xy=np.zeros((0, 2)),
                 trunk_r=np.zeros(0), trunk_h=np.zeros(0), canopy_r=np.zeros(0),
                 tree_z0=np.zeros(0), tree_rgb=np.zeros((0, 3)), car_xy=np.zeros((0, 2)),
                 car_yaw=np.zeros(0), car_lwh=np.zeros((0, 3)), car_z0=np.zeros(0),
                 car_rgb=np.zeros((0, 3)), mov_s0=np.zeros(0), mov_speed=np.zeros(0),
                 mov_d=np.zeros(0), mov_lwh=np.zeros((0, 3)), mov_rgb=np.zeros((0, 3)))
    empty.update(objects)
    return dataclasses.replace(world, **empty)


def _poles(world: World, xy: list) -> World:
    xy = np.asarray(xy, float)
    n = len(xy)
    return _bare(world, pole_xy=xy, pole_r=np.full(n, 0.15), pole_z0=np.full(n, 148.0),
                 pole_h=np.full(n, 8.0))


def _static(T: np.ndarray):
    return lambda t_us: np.repeat(T[None], len(t_us), axis=0)


def _moving_east(speed_mps: float):
    def pose(t_us: np.ndarray) -> np.ndarray:
        dt = (np.asarray(t_us) - T0_US) * 1e-6
        return np.stack([make_pose(np.eye(3), ORIGIN + [speed_mps * s, 0.0, 1.7]) for s in dt])
    return pose


def _peak_range_m(scan, row: int) -> float:
    return float(np.argmax(scan.power[row]) * scan.range_res_m + RADAR_RANGE_OFFSET_M)


# T_applanix_radar = identity: radar x = east, y = north, azimuth a points at (cos a, sin a)
IDENTITY = np.eye(4)


def test_scan_layout_and_stamps(world):
    sim = RadarSimulator(world, CFG, weather_params("sunny"), IDENTITY)
    scan = sim.scan(_moving_east(10.0), T0_US, sensor_rng(0, "radar"))
    assert scan.power.shape == (CFG.azimuths, CFG.range_bins) and scan.power.dtype == np.uint8
    np.testing.assert_array_equal(np.diff(scan.azimuth_t_us), np.full(CFG.azimuths - 1, 625))
    assert scan.t_us == scan.azimuth_t_us[199] and scan.azimuth_t_us[0] == T0_US
    assert np.all(scan.encoder < CFG.encoder_size) and np.all(np.diff(scan.encoder.astype(int)) > 0)
    assert np.all(scan.power[:, : int(round(2.5 / CFG.range_res_m))] == 0)
    assert np.all(scan.valid)


def test_png_round_trip(world, tmp_path):
    sim = RadarSimulator(world, CFG, weather_params("snow"), IDENTITY)
    scan = sim.scan(_moving_east(10.0), T0_US, sensor_rng(1, "radar"))
    path = tmp_path / f"{scan.t_us}.png"
    encode_radar_png(path, scan)
    back = decode_radar_png(path, CFG.range_res_m, expected_bins=CFG.range_bins)
    for name in ("azimuth_t_us", "encoder", "valid", "power"):
        np.testing.assert_array_equal(getattr(back, name), getattr(scan, name))
    assert back.t_us == scan.t_us


def test_same_seed_same_scan_other_seed_other_speckle(world):
    sim = RadarSimulator(world, CFG, weather_params("rain"), IDENTITY)
    a = sim.scan(_moving_east(8.0), T0_US, sensor_rng(4, "radar"))
    b = sim.scan(_moving_east(8.0), T0_US, sensor_rng(4, "radar"))
    c = sim.scan(_moving_east(8.0), T0_US, sensor_rng(5, "radar"))
    np.testing.assert_array_equal(a.power, b.power)
    assert np.mean(a.power != c.power) > 0.3


def test_pole_at_its_range_and_azimuth(world):
    w = _poles(world, [ORIGIN[:2] + [20.0, 0.0], ORIGIN[:2] + [0.0, 35.0]])
    sim = RadarSimulator(w, CFG, weather_params("sunny"), IDENTITY)
    scan = sim.scan(_static(make_pose(np.eye(3), ORIGIN + [0, 0, 1.7])), T0_US, sensor_rng(0, "radar"))
    # azimuth 0 looks east at the pole 20 m away (front face at 20 - 0.15 m)
    assert abs(_peak_range_m(scan, 0) - 19.85) <= CFG.range_res_m
    assert scan.power[0].max() > 150
    # azimuth 100 (90 deg) looks north at the pole 35 m away
    assert abs(_peak_range_m(scan, 100) - 34.85) <= CFG.range_res_m
    # the strongest azimuth of each pole is the one pointing at it (beam pattern)
    strongest = scan.power.max(axis=1)
    assert int(np.argmax(strongest[:50])) in (0, 1) or int(np.argmax(strongest[350:])) == 49
    assert 95 <= int(np.argmax(strongest[50:150])) + 50 <= 105


def test_motion_distortion_uses_each_azimuth_pose(world):
    """Moving east at 10 m/s: the west pole is seen 125 ms (1.25 m) after the east one."""
    w = _poles(world, [ORIGIN[:2] + [20.0, 0.0], ORIGIN[:2] + [-20.0, 0.0]])
    sim = RadarSimulator(w, CFG, weather_params("sunny"), IDENTITY)
    seen: list[np.ndarray] = []
    move = _moving_east(10.0)

    def recording(t_us):
        seen.append(np.asarray(t_us))
        return move(t_us)

    scan = sim.scan(recording, T0_US, sensor_rng(0, "radar"))
    np.testing.assert_array_equal(seen[0], scan.azimuth_t_us)
    assert abs(_peak_range_m(scan, 0) - 19.85) <= CFG.range_res_m  # azimuth 0 at t = 0
    assert abs(_peak_range_m(scan, 200) - 21.10) <= CFG.range_res_m  # azimuth 200 at t = 125 ms


def test_facade_occludes_the_pole_behind_it(world):
    pole = ORIGIN[:2] + [20.0, 0.0]
    wall = dict(fac_p0=np.array([ORIGIN[:2] + [7.0, -5.0]]), fac_p1=np.array([ORIGIN[:2] + [7.0, 5.0]]),
                fac_z0=np.array([148.0]), fac_height=np.array([10.0]), fac_tex=np.array([0]),
                fac_u0=np.array([0.0]), fac_refl=np.array([30.0]))
    pose = _static(make_pose(np.eye(3), ORIGIN + [0, 0, 1.7]))
    free = RadarSimulator(_poles(world, [pole]), CFG, weather_params("sunny"), IDENTITY)
    hidden = RadarSimulator(_bare(world, pole_xy=np.array([pole]), pole_r=np.array([0.15]),
                                  pole_z0=np.array([148.0]), pole_h=np.array([8.0]), **wall),
                            CFG, weather_params("sunny"), IDENTITY)
    a = free.scan(pose, T0_US, sensor_rng(0, "radar"))
    b = hidden.scan(pose, T0_US, sensor_rng(0, "radar"))
    pole_bins = slice(int((19.5 - RADAR_RANGE_OFFSET_M) / CFG.range_res_m),
                      int((20.5 - RADAR_RANGE_OFFSET_M) / CFG.range_res_m))
    assert a.power[0, pole_bins].max() > 150
    assert b.power[0, pole_bins].max() < 90  # only noise behind the wall
    assert abs(_peak_range_m(b, 0) - 7.0) <= CFG.range_res_m
    # a perpendicular wall makes a double-bounce ghost at twice its range
    ghost_bins = slice(int((13.5 - RADAR_RANGE_OFFSET_M) / CFG.range_res_m),
                       int((14.5 - RADAR_RANGE_OFFSET_M) / CFG.range_res_m))
    noise = np.median(b.power[:, ghost_bins])
    assert a.power[0, ghost_bins].max() < 90 < b.power[0, ghost_bins].max()
    assert b.power[0, ghost_bins].max() > noise + 40


def test_snow_adds_near_clutter_but_keeps_the_scene(world):
    pose = _moving_east(10.0)
    clear = RadarSimulator(world, CFG, weather_params("sunny"), IDENTITY)
    snow = RadarSimulator(world, CFG, weather_params("snow"), IDENTITY)
    a = clear.scan(pose, T0_US, sensor_rng(0, "radar"))
    b = snow.scan(pose, T0_US, sensor_rng(0, "radar"))
    near = slice(int(4 / CFG.range_res_m), int(12 / CFG.range_res_m))
    assert b.power[:, near].astype(float).mean() > a.power[:, near].astype(float).mean() + 2
    pa, pb = extract_points(a).xy, extract_points(b).xy
    d = np.min(np.linalg.norm(pa[:, None] - pb[None], axis=2), axis=1)
    assert np.mean(d < 0.5) > 0.8  # the strong returns are the same targets


def test_pose_fn_of_wrong_shape(world):
    sim = RadarSimulator(world, CFG, weather_params("sunny"), IDENTITY)
    with pytest.raises(SimulationError, match=r"pose_fn returned shape \(4, 4\), expected \(400, 4, 4\)"):
        sim.scan(lambda t: np.eye(4), T0_US, sensor_rng(0, "radar"))


def test_bad_extrinsics(world):
    with pytest.raises(SimulationError, match=r"T_applanix_radar must be a 4x4 rigid.*\(3, 3\)"):
        RadarSimulator(world, CFG, weather_params("sunny"), np.eye(3))


def test_config_is_validated():
    with pytest.raises(ValueError, match=r"encoder_size \(5601\) must be a multiple of azimuths"):
        RadarSimConfig(encoder_size=5601)
    with pytest.raises(ValueError, match="range_exponent must be in"):
        RadarSimConfig(range_exponent=5.0)
