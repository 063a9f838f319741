"""Motion: analytic derivatives agree with the poses, real pieces look like driving, bad input."""
from __future__ import annotations

import numpy as np
import pytest

from hybrid.constants import GRAVITY_MPS2
from hybrid.errors import SimulationError
from hybrid.geometry import so3_log
from hybrid.sim.motion import Motion

DEMO = "boreas-2021-08-05-13-34"


@pytest.fixture(scope="module")
def proc() -> Motion:
    return Motion.procedural(seed=11, length_m=600.0)


@pytest.fixture(scope="module")
def demo() -> Motion:
    return Motion.from_boreas_demo(DEMO, 400.0, 200.0)


@pytest.mark.parametrize("which", ["proc", "demo"])
def test_derivatives_match_finite_differences(which, request):
    m: Motion = request.getfixturevalue(which)
    t = m.stamps(7.0)[1:-1]
    h = 500  # us
    p_lo, p_hi = m.pose(t - h), m.pose(t + h)
    v_fd = (p_hi[:, :3, 3] - p_lo[:, :3, 3]) / (2 * h * 1e-6)
    np.testing.assert_allclose(m.velocity_enu(t), v_fd, atol=2e-4)
    a_fd = (m.velocity_enu(t + h) - m.velocity_enu(t - h)) / (2 * h * 1e-6)
    np.testing.assert_allclose(m.acceleration_enu(t), a_fd, atol=0.05)  # cubic: accel is C0
    w_fd = so3_log(np.swapaxes(p_lo[:, :3, :3], 1, 2) @ p_hi[:, :3, :3]) / (2 * h * 1e-6)
    np.testing.assert_allclose(m.omega_b(t), w_fd, atol=2e-5)
    al_fd = (m.omega_b(t + h) - m.omega_b(t - h)) / (2 * h * 1e-6)
    np.testing.assert_allclose(m.angular_acceleration_b(t), al_fd, atol=0.02)


def test_lever_arm_specific_force_is_second_derivative_of_the_point(proc):
    r_b = np.array([0.3, -1.2, 0.8])
    t = proc.stamps(3.0)[2:-2]
    h = 2000

    def point(tt):
        T = proc.pose(tt)
        return T[:, :3, 3] + T[:, :3, :3] @ r_b

    a_fd = (point(t + h) - 2 * point(t) + point(t - h)) / (h * 1e-6) ** 2
    R = proc.rotation(t)
    f_expected = np.einsum("nji,nj->ni", R, a_fd + [0.0, 0.0, GRAVITY_MPS2])
    np.testing.assert_allclose(proc.specific_force_b(t, r_b), f_expected, atol=0.05)


def test_procedural_starts_at_rest_reading_gravity_and_is_seeded():
    m = Motion.procedural(seed=5, length_m=200.0)
    t0 = np.array([m.t0_us])
    assert np.linalg.norm(m.velocity_enu(t0)) < 1e-3
    np.testing.assert_allclose(m.specific_force_b(t0), [[0.0, 0.0, GRAVITY_MPS2]], atol=1e-3)
    assert m.length_m() == pytest.approx(200.0, rel=0.02)
    t = m.stamps(2.0)
    np.testing.assert_array_equal(Motion.procedural(seed=5, length_m=200.0).pose(t), m.pose(t))
    other = Motion.procedural(seed=6, length_m=200.0)
    assert not np.allclose(other.pose(other.stamps(2.0))[-1], m.pose(t)[-1])


def test_procedural_drive_is_plausible(proc):
    t = proc.stamps(20.0)
    v = proc.velocity_enu(t)
    speed = np.linalg.norm(v, axis=1)
    fwd = proc.pose(t)[:, :3, 1]
    moving = speed > 1.0
    assert np.min(np.sum(fwd[moving] * v[moving], axis=1) / speed[moving]) > 0.999  # no sideslip
    assert speed.max() < 20.0
    assert np.abs(proc.acceleration_enu(t)).max() < 6.0  # comfortable driving [m/s^2]
    assert np.abs(proc.omega_b(t)[:, 2]).max() > 0.1  # it does turn


def test_demo_piece_follows_the_real_drive(demo, boreas_demo):
    assert demo.length_m() == pytest.approx(200.0, rel=0.01)
    full = Motion.from_boreas_demo(DEMO, 400.0, 200.0, demo_root=boreas_demo)  # 10 Hz originals
    t = demo.stamps(5.0)
    gap = np.linalg.norm(demo.pose(t)[:, :3, 3] - full.pose(t)[:, :3, 3], axis=1)
    assert gap.max() < 0.05  # shipped decimated poses reproduce the full-rate drive [m]
    v = demo.velocity_enu(t)
    speed = np.linalg.norm(v, axis=1)
    moving = speed > 3.0
    fwd = demo.pose(t)[moving, :3, 1]
    assert np.min(np.sum(fwd * v[moving], axis=1) / speed[moving]) > 0.97  # Applanix y forward


def test_unknown_demo_sequence():
    with pytest.raises(SimulationError, match="boreas-2000-01-01-00-00.*not found.*available"):
        Motion.from_boreas_demo("boreas-2000-01-01-00-00", 0.0, 100.0)


def test_demo_piece_beyond_the_drive():
    with pytest.raises(SimulationError, match="exceeds the drive"):
        Motion.from_boreas_demo(DEMO, 7900.0, 500.0)


def test_procedural_too_short():
    with pytest.raises(SimulationError, match="length_m must be >= 10 m, got 5"):
        Motion.procedural(seed=0, length_m=5.0)


def test_query_outside_the_span(proc):
    with pytest.raises(SimulationError, match="outside the simulated span"):
        proc.pose(np.array([proc.t_fit1_us + 1]))
