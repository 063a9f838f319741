"""The procedural world: seeded, deterministic, clear of the road, moving cars that move."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial import cKDTree

from hybrid.errors import ConfigError, SimulationError
from hybrid.configio import build_dataclass
from hybrid.geometry import make_pose, rot_z
from hybrid.sim.sensor_config import WorldConfig
from hybrid.sim.world import World
from hybrid.sim.world_layout import box_corners_xy


def _arc_route(n: int = 200, radius_m: float = 120.0, step_m: float = 1.5) -> np.ndarray:
    """Applanix poses along a left-hand arc (y forward = direction of travel), ENU, z = 150 m."""
    theta = np.arange(n) * step_m / radius_m
    T = np.empty((n, 4, 4))
    for i, th in enumerate(theta):
        pos = np.array([6.2e5 + radius_m * np.sin(th), 4.85e6 + radius_m * (1 - np.cos(th)), 150.0])
        # heading of travel = th from east; the Applanix y axis points along it
        T[i] = make_pose(rot_z(th - np.pi / 2), pos)
    return T


@pytest.fixture(scope="module")
def route() -> np.ndarray:
    return _arc_route()


@pytest.fixture(scope="module")
def world(route) -> World:
    return World.generate(route, seed=5)


def _arrays(w: World) -> dict:
    return {f.name: getattr(w, f.name) for f in dataclasses.fields(w)
            if isinstance(getattr(w, f.name), np.ndarray)}


def test_same_seed_same_world(route, world):
    again = World.generate(route, seed=5)
    for name, arr in _arrays(world).items():
        np.testing.assert_array_equal(arr, getattr(again, name), err_msg=name)


def test_different_seed_different_world(route, world):
    other = World.generate(route, seed=6)
    assert not np.array_equal(world.pole_xy, other.pole_xy)
    assert not np.array_equal(world.ground_tile, other.ground_tile)


def test_scene_is_populated(world):
    # ~300 m of road plus 2 x 80 m margins
    assert 250 < world.route_length_m < 500
    assert len(world.fac_p0) > 20 and len(world.pole_xy) > 10 and len(world.tree_xy) > 5
    assert len(world.car_xy) > 3 and len(world.ground_quads) > 300
    assert world.facade_textures.dtype == np.uint8 and world.facade_textures.shape[-1] == 3
    assert 0.5 < world.ground_tile.min() and world.ground_tile.max() < 1.5


def test_objects_stay_off_the_road(world):
    tree = cKDTree(world.route_xy)
    lane = world.cfg.lane_width_m
    # left road edge at 1.5 lanes from the driven path: facades, poles, trees beyond it
    for pts in (world.fac_p0, world.fac_p1, world.pole_xy, world.tree_xy):
        dist, _ = tree.query(pts)
        assert dist.min() > 0.5 * lane + 1.0
    corners = box_corners_xy(world.car_xy, world.car_yaw, world.car_lwh[:, 0], world.car_lwh[:, 1])
    dist, _ = tree.query(corners.reshape(-1, 2))
    assert dist.min() > 0.5 * lane  # parked cars stay out of the driven lane


def test_moving_cars_drive_at_their_speed(world):
    assert len(world.mov_s0) >= 1
    xy0, yaw0, _ = world.moving_cars(np.array([10_000_000]))
    xy1, _, _ = world.moving_cars(np.array([10_100_000]))
    step = np.linalg.norm(xy1[0] - xy0[0], axis=1)
    # 0.1 s at 6..14 m/s (a wrap-around jump would be ~ the route length); the speed is along
    # the driven path, so on the inner lane of this 120 m arc it is 3.5 m / 120 m = 3 % lower
    wrap = step > 10
    np.testing.assert_allclose(step[~wrap], 0.1 * world.mov_speed[~wrap] * (1 - 3.5 / 120), rtol=0.005)
    heading = np.stack([np.cos(yaw0[0]), np.sin(yaw0[0])], 1)
    moved = (xy1[0] - xy0[0])[~wrap]
    assert np.all(np.einsum("ij,ij->i", heading[~wrap], moved) > 0)  # they drive forwards


def test_standing_car_route(route):
    w = World.generate(route[:1], seed=1)
    assert w.route_length_m >= 2 * w.cfg.end_margin_m
    assert len(w.fac_p0) > 0


def test_route_of_wrong_shape():
    with pytest.raises(SimulationError, match=r"\(N, 4, 4\).*got shape \(3, 4\)"):
        World.generate(np.zeros((3, 4)), seed=0)


def test_route_with_nan(route):
    bad = route.copy()
    bad[3, 0, 3] = np.nan
    with pytest.raises(SimulationError, match="NaN or inf"):
        World.generate(bad, seed=0)


def test_world_config_is_validated():
    with pytest.raises(ValueError, match="building_prob must be in"):
        WorldConfig(building_prob=1.5)
    with pytest.raises(ConfigError, match="setback_m must be"):
        build_dataclass(WorldConfig, {"setback_m": [5.0, 2.0]}, "sim.world")
