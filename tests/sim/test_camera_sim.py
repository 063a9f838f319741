"""Camera simulator: known-answer depth, determinism, weather photometry, and optical flow."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hybrid.errors import SimulationError
from hybrid.geometry import inverse, make_pose, rot_z
from hybrid.sim.camera import CameraSimulator
from hybrid.sim.camera_flow import motion_flow, tracked_flow_error
from hybrid.sim.config import sensor_rng
from hybrid.sim.motion import Motion
from hybrid.sim.sensor_config import CameraSimConfig
from hybrid.sim.weather import weather_params
from hybrid.sim.world import World

CFG = CameraSimConfig()
# Boreas' P_camera scaled to 320 x 256 (what hybrid.sim.calibration gives)
K = np.array([[1460.98 * 320 / 2448, 0.0, 1230.0 * 320 / 2448],
              [0.0, 1460.93 * 256 / 2048, 1035.08 * 256 / 2048], [0.0, 0.0, 1.0]])
# A forward-looking camera 0.5 m ahead of and 0.2 m above the Applanix origin:
# camera x = Applanix x (right), camera y = -Applanix z (down), camera z = Applanix y (forward)
T_APPLANIX_CAMERA = make_pose(np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]), [0.0, 0.5, 0.2])
CAMERA_HEIGHT_M = 1.7 + 0.2  # WorldConfig.ground_below_applanix_m + 0.2
ORIGIN = np.array([6.2e5, 4.85e6, 150.0])
# Flow must be at least this much worse (median LK end-point error) in bad weather.
MIN_FLOW_DEGRADATION = 2.0
# Median LK end-point error in clear weather: on a real drive (turns at 20 deg/s, 10 m/s, flows
# of 5-30 px at 10 Hz, LK's aperture problem on kerbs) and for one controlled step.
MAX_CLEAR_FLOW_EPE_PX = 2.0
MAX_STEP_FLOW_EPE_PX = 0.5


def _bare(world: World, **objects) -> World:
    empty = {name: getattr(world, name)[:0] for name in (
        "fac_p0", "fac_p1", "fac_z0", "fac_height", "fac_tex", "fac_u0", "fac_refl", "pole_xy",
        "pole_r", "pole_z0", "pole_h", "tree_xy", "trunk_r", "trunk_h", "canopy_r", "tree_z0",
        "tree_rgb", "car_xy", "car_yaw", "car_lwh", "car_z0", "car_rgb", "mov_s0", "mov_speed",
        "mov_d", "mov_lwh", "mov_rgb")}
    empty.update(objects)
    return dataclasses.replace(world, **empty)


@pytest.fixture(scope="module")
def straight_world() -> World:
    route = np.stack([make_pose(rot_z(-np.pi / 2), ORIGIN + [1.5 * i, 0.0, 0.0]) for i in range(100)])
    return World.generate(route, seed=2)


def _camera_pose(x_m: float = 30.0) -> np.ndarray:
    """Camera of a car standing on the route, x_m east of its start, looking east."""
    T_enu_applanix = make_pose(rot_z(-np.pi / 2), ORIGIN + [x_m, 0.0, 0.0])
    return T_enu_applanix @ T_APPLANIX_CAMERA


def test_ground_depth_known_answer(straight_world):
    sim = CameraSimulator(_bare(straight_world), CFG, weather_params("sunny"), K, T_APPLANIX_CAMERA)
    depth = sim.render_depth(_camera_pose(), 0)
    assert depth.shape == (CFG.height, CFG.width) and depth.dtype == np.float32
    v = np.arange(CFG.height)
    below = (v - K[1, 2]) / K[1, 1] > CAMERA_HEIGHT_M / CFG.max_depth_m
    expected = CAMERA_HEIGHT_M / ((v[below] - K[1, 2]) / K[1, 1])
    np.testing.assert_allclose(depth[below, 160], expected, rtol=1e-4)
    assert np.all(np.isinf(depth[v < K[1, 2] - 1]))  # the sky


def test_facade_depth_known_answer(straight_world):
    p0, p1 = ORIGIN[:2] + [45.0, 20.0], ORIGIN[:2] + [45.0, -20.0]  # a wall across the road
    wall = _bare(straight_world, fac_p0=np.array([p0]), fac_p1=np.array([p1]),
                 fac_z0=np.array([ORIGIN[2] - 1.7]), fac_height=np.array([12.0]),
                 fac_tex=np.array([0]), fac_u0=np.array([0.0]), fac_refl=np.array([30.0]))
    sim = CameraSimulator(wall, CFG, weather_params("sunny"), K, T_APPLANIX_CAMERA)
    T_enu_camera = _camera_pose(30.0)
    depth = sim.render_depth(T_enu_camera, 0)
    # 15 m ahead of the Applanix origin, 14.5 m ahead of the camera; a plane facing the camera
    np.testing.assert_allclose(depth[40:120, 40:280], 14.5, rtol=1e-4)
    rgb = sim.render(T_enu_camera, 0, sensor_rng(0, "camera"))
    sky = CameraSimulator(_bare(straight_world), CFG, weather_params("sunny"), K,
                          T_APPLANIX_CAMERA).render(T_enu_camera, 0, sensor_rng(0, "camera"))
    assert np.abs(rgb[40:120].astype(int) - sky[40:120]).mean() > 30  # the wall is drawn


def test_same_seed_same_image_and_weather_keeps_geometry(straight_world):
    T = _camera_pose()
    clear = CameraSimulator(straight_world, CFG, weather_params("sunny"), K, T_APPLANIX_CAMERA)
    snow = CameraSimulator(straight_world, CFG, weather_params("snow"), K, T_APPLANIX_CAMERA)
    a = snow.render(T, 5, sensor_rng(1, "camera"))
    b = snow.render(T, 5, sensor_rng(1, "camera"))
    c = snow.render(T, 5, sensor_rng(2, "camera"))
    assert a.shape == (CFG.height, CFG.width, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)  # other flakes
    np.testing.assert_array_equal(clear.render_depth(T, 5), snow.render_depth(T, 5))
    assert np.abs(clear.render(T, 5, sensor_rng(1, "camera")).astype(int) - a).mean() > 10


def test_weather_photometry(straight_world):
    T = _camera_pose()
    img = {name: CameraSimulator(straight_world, CFG, weather_params(name), K, T_APPLANIX_CAMERA)
           .render(T, 0, sensor_rng(0, "camera")).astype(float) for name in
           ("sunny", "night", "glare", "fog")}
    depth = CameraSimulator(straight_world, CFG, weather_params("sunny"), K,
                            T_APPLANIX_CAMERA).render_depth(T, 0)
    assert img["night"].mean() < 0.3 * img["sunny"].mean()
    assert np.mean(img["glare"] >= 250) > 0.02 > np.mean(img["sunny"] >= 250)
    far = np.isfinite(depth) & (depth > 40)
    assert img["fog"][far].std() < 0.5 * img["sunny"][far].std()


@pytest.fixture(scope="module")
def flow_errors() -> dict[str, float]:
    """Mean over 4 frame pairs (10 Hz) of the median LK end-point error [px], per weather."""
    motion = Motion.procedural(0, 300.0)
    world = World.generate(motion.pose(motion.stamps(5.0)), seed=0)
    out = {}
    for name in ("sunny", "snow", "rain", "night"):
        sim = CameraSimulator(world, CFG, weather_params(name), K, T_APPLANIX_CAMERA)
        rng = sensor_rng(0, "camera")
        epe = []
        for t0 in motion.t0_us + np.array([4, 8, 12, 16]) * 1_000_000:
            t = np.array([t0, t0 + 100_000])
            T_enu_camera = motion.pose(t) @ T_APPLANIX_CAMERA
            img0, img1 = (sim.render(T_enu_camera[i], int(t[i]), rng) for i in range(2))
            flow, valid = motion_flow(sim.render_depth(T_enu_camera[0], int(t[0])), K,
                                      inverse(T_enu_camera[0]) @ T_enu_camera[1])
            epe.append(tracked_flow_error(img0, img1, flow, valid))
        out[name] = float(np.mean(epe))
    return out


def test_camera_carries_the_motion_in_clear_weather(flow_errors):
    assert flow_errors["sunny"] < MAX_CLEAR_FLOW_EPE_PX, flow_errors


@pytest.mark.parametrize("name", ["snow", "rain", "night"])
def test_bad_weather_loses_the_flow(flow_errors, name):
    assert flow_errors[name] >= MIN_FLOW_DEGRADATION * flow_errors["sunny"], flow_errors


@pytest.mark.parametrize("yaw_deg", [0.0, 1.5])
def test_rendering_is_consistent_with_the_depth(straight_world, yaw_deg):
    """One 10 Hz step of 0.8 m (8 m/s) with a turn: LK tracks follow render_depth's flow."""
    sim = CameraSimulator(straight_world, CFG, weather_params("sunny"), K, T_APPLANIX_CAMERA)
    T_enu_applanix = make_pose(rot_z(-np.pi / 2), ORIGIN + [35.0, 0.0, 0.0])
    T0 = T_enu_applanix @ T_APPLANIX_CAMERA
    T1 = T_enu_applanix @ make_pose(rot_z(np.deg2rad(yaw_deg)), [0.0, 0.8, 0.0]) @ T_APPLANIX_CAMERA
    rng = sensor_rng(0, "camera")
    flow, valid = motion_flow(sim.render_depth(T0, 0), K, inverse(T0) @ T1)
    assert np.median(np.linalg.norm(flow[valid], axis=-1)) > 2.0  # the image really moves
    epe = tracked_flow_error(sim.render(T0, 0, rng), sim.render(T1, 0, rng), flow, valid)
    assert epe < MAX_STEP_FLOW_EPE_PX


def test_motion_flow_of_a_pure_rotation():
    depth = np.full((CFG.height, CFG.width), 20.0, np.float32)
    yaw = np.deg2rad(1.0)  # camera turns right about its y axis (down)
    R = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    flow, valid = motion_flow(depth, K, make_pose(R, np.zeros(3)))
    assert valid.all()
    # the principal point moves left by f tan(yaw)
    cy, cx = int(round(K[1, 2])), int(round(K[0, 2]))
    assert flow[cy, cx, 0] == pytest.approx(-K[0, 0] * np.tan(yaw), rel=1e-2)


def test_bad_intrinsics(straight_world):
    with pytest.raises(SimulationError, match=r"K must be a \(3, 3\) intrinsic matrix.*\(2, 2\)"):
        CameraSimulator(straight_world, CFG, weather_params("sunny"), np.eye(2), T_APPLANIX_CAMERA)


def test_bad_camera_pose(straight_world):
    sim = CameraSimulator(straight_world, CFG, weather_params("sunny"), K, T_APPLANIX_CAMERA)
    with pytest.raises(SimulationError, match=r"T_enu_camera must be \(4, 4\), got \(3, 4\)"):
        sim.render(np.eye(4)[:3], 0, sensor_rng(0, "camera"))


def test_config_is_validated():
    with pytest.raises(ValueError, match="CameraSimConfig.width must be > 0"):
        CameraSimConfig(width=0)
