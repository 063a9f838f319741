"""Geometry: exp/log, Euler convention, Boreas pose convention on real data."""
from pathlib import Path

import numpy as np
import pytest

from hybrid import geometry as g

DEMO = Path(__file__).resolve().parents[2] / "shared" / "boreas-demo"
if not DEMO.is_dir():
    DEMO = Path(__file__).resolve().parents[1].parent / "shared" / "boreas-demo"


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def test_euler_matches_elementary_product(rng):
    for _ in range(50):
        r, p, y = rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5), rng.uniform(-np.pi, np.pi)
        R = g.euler_to_rot([r, p, y])
        assert np.allclose(R, g.rot_z(y) @ g.rot_y(p) @ g.rot_x(r))
        assert np.allclose(g.rot_to_euler(R), [r, p, y])


def test_euler_batched_and_gimbal_lock():
    rpy = np.array([[0.1, 0.2, 0.3], [0.0, np.pi / 2, 0.4]])
    R = g.euler_to_rot(rpy)
    assert R.shape == (2, 3, 3)
    back = g.rot_to_euler(R)
    assert np.allclose(g.euler_to_rot(back), R, atol=1e-9)
    assert back[1, 0] == 0.0  # documented: roll set to 0 at the singularity


@pytest.mark.parametrize("scale", [1e-9, 1e-4, 0.5, 3.0])
def test_so3_se3_exp_log_round_trip(rng, scale):
    for _ in range(20):
        phi = rng.normal(size=3)
        phi = phi / np.linalg.norm(phi) * min(scale, np.pi - 1e-3)
        R = g.so3_exp(phi)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.allclose(g.so3_log(R), phi, atol=1e-9)
        xi = np.concatenate([phi, rng.normal(size=3) * 5])
        assert np.allclose(g.se3_log(g.se3_exp(xi)), xi, atol=1e-8)


def test_so3_log_near_pi():
    phi = np.array([0.0, 0.0, np.pi - 1e-6])
    assert np.allclose(g.so3_exp(g.so3_log(g.so3_exp(phi))), g.so3_exp(phi), atol=1e-6)


def test_inverse_relative_compose(rng):
    Ts = g.vec_to_pose(rng.normal(size=(5, 6)))
    assert np.allclose(g.inverse(Ts) @ Ts, np.eye(4), atol=1e-12)
    rel = g.relative(Ts[:-1], Ts[1:])
    assert np.allclose(g.compose_relative(Ts[0], rel), Ts, atol=1e-9)


def test_vec_pose_round_trip(rng):
    v = rng.normal(size=(30, 6)) * [3, 3, 3, 0.5, 0.5, 2]
    v[:, 5] = np.clip(v[:, 5], -3.1, 3.1)
    assert np.allclose(g.pose_to_vec(g.vec_to_pose(v)), v, atol=1e-9)


def test_interpolate_poses_midpoint():
    A = np.eye(4)
    B = g.make_pose(g.rot_z(0.4), [2.0, 0.0, 0.0])
    mid = g.interpolate_poses(np.array([0.0, 1.0]), np.stack([A, B]), np.array([0.5]))[0]
    assert np.allclose(mid[:3, 3], [1.0, 0.0, 0.0])
    assert np.isclose(g.rotation_angle(mid[:3, :3]), 0.2)


def test_orthonormalize_returns_rotation(rng):
    R = g.so3_exp(rng.normal(size=3)) + 1e-3 * rng.normal(size=(3, 3))
    Q = g.orthonormalize(R)
    assert np.allclose(Q.T @ Q, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(Q), 1.0)


def test_boreas_angles_round_trip(rng):
    rph = np.stack([rng.uniform(-0.2, 0.2, 10), rng.uniform(-0.2, 0.2, 10),
                    rng.uniform(-np.pi, np.pi, 10)], axis=-1)
    R = g.boreas_rotation(rph[:, 0], rph[:, 1], rph[:, 2])
    assert np.allclose(g.boreas_angles(R), rph)


@pytest.mark.skipif(not DEMO.is_dir(), reason="shared/boreas-demo not beside the checkout")
def test_boreas_convention_forward_axis_along_velocity():
    """DESIGN §4: lidar poses mapped to the Applanix frame have y (forward) along velocity."""
    seq = DEMO / "gt" / "boreas-2021-08-05-13-34"
    rows = np.loadtxt(seq / "applanix" / "lidar_poses.csv", delimiter=",", skiprows=1)[::20]
    T_applanix_lidar = np.loadtxt(seq / "calib" / "T_applanix_lidar.txt")
    R = g.boreas_rotation(rows[:, 7], rows[:, 8], rows[:, 9])
    T_enu_lidar = g.make_pose(R, rows[:, 1:4])
    T_enu_applanix = T_enu_lidar @ g.inverse(T_applanix_lidar)
    vel = rows[:, 4:7]
    speed = np.linalg.norm(vel, axis=1)
    moving = speed > 2.0
    assert moving.sum() > 50
    fwd = T_enu_applanix[moving, :3, 1]
    dots = np.einsum("ij,ij->i", fwd, vel[moving] / speed[moving, None])
    # Median >= 0.999 (DESIGN §4); side-slip in turns and road grade keep a few samples lower.
    assert np.median(dots) >= 0.999
    assert np.percentile(dots, 5) >= 0.995
    # The other convention (Rz Ry Rx as R_enu_sensor) must fail this check.
    R_wrong = np.swapaxes(R, 1, 2)
    fwd_wrong = (g.make_pose(R_wrong, rows[:, 1:4]) @ g.inverse(T_applanix_lidar))[moving, :3, 1]
    dots_wrong = np.einsum("ij,ij->i", fwd_wrong, vel[moving] / speed[moving, None])
    assert np.median(dots_wrong) < 0.9
