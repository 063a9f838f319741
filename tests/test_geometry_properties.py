"""Property tests (hypothesis) for the geometry round trips, with the angle pushed to pi and to 0.

The rotation-vector log is checked against the exact input, not against another implementation:
``so3_exp`` builds R from an axis and angle, ``so3_log`` must give that axis and angle back.
"""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid import geometry as g

finite = st.floats(-1.0, 1.0, allow_nan=False)
axis = st.tuples(finite, finite, finite).filter(lambda v: np.linalg.norm(v) > 1e-3)
# Angles below pi only (at exactly pi the axis sign is arbitrary); the gap to pi spans 1e-13..1.
gap_to_pi = st.floats(1e-13, 1.0)
small_angle = st.floats(0.0, 1e-5)
translation = st.tuples(*(st.floats(-100.0, 100.0, allow_nan=False),) * 3)


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


@settings(max_examples=300, deadline=None)
@given(axis, gap_to_pi)
def test_so3_log_exact_near_pi(ax, gap):
    phi = _unit(ax) * (np.pi - gap)
    assert np.linalg.norm(g.so3_log(g.so3_exp(phi)) - phi) < 1e-12


@settings(max_examples=200, deadline=None)
@given(axis, small_angle)
def test_so3_log_exact_near_zero(ax, theta):
    phi = _unit(ax) * theta
    assert np.linalg.norm(g.so3_log(g.so3_exp(phi)) - phi) < 1e-15


@settings(max_examples=200, deadline=None)
@given(axis, st.floats(0.0, np.pi - 1e-9), translation)
def test_se3_exp_log_round_trip(ax, theta, v):
    xi = np.concatenate([_unit(ax) * theta, v])
    T = g.se3_exp(xi)
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
    assert np.allclose(g.se3_log(T), xi, atol=1e-8 * (1.0 + np.linalg.norm(v)))


@settings(max_examples=200, deadline=None)
@given(axis, st.floats(0.0, np.pi - 1e-9))
def test_so3_log_angle_matches_rotation_angle(ax, theta):
    R = g.so3_exp(_unit(ax) * theta)
    assert abs(np.linalg.norm(g.so3_log(R)) - theta) < 1e-12
    assert abs(g.rotation_angle(R) - theta) < 1e-6  # the KITTI arccos form is coarser near 0 and pi


@settings(max_examples=200, deadline=None)
@given(st.floats(-np.pi + 1e-6, np.pi - 1e-6), st.floats(-1.5, 1.5), st.floats(-np.pi + 1e-6, np.pi - 1e-6))
def test_euler_and_boreas_angles_round_trip(roll, pitch, yaw):
    R = g.euler_to_rot([roll, pitch, yaw])
    assert np.allclose(g.rot_to_euler(R), [roll, pitch, yaw], atol=1e-9)
    R_enu_sensor = g.boreas_rotation(roll, pitch, yaw)
    assert np.allclose(R_enu_sensor, R.T)
    assert np.allclose(g.boreas_angles(R_enu_sensor), [roll, pitch, yaw], atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(axis, gap_to_pi, translation)
def test_inverse_and_relative_near_pi(ax, gap, t):
    T = g.make_pose(g.so3_exp(_unit(ax) * (np.pi - gap)), np.asarray(t))
    assert np.allclose(g.inverse(T) @ T, np.eye(4), atol=1e-12)
    assert np.allclose(g.relative(T, T), np.eye(4), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(axis, gap_to_pi, axis, st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_interpolation_is_geodesic_near_pi(ax0, gap, ax_step, step, alpha):
    """Half-way (any fraction) along a rotation step from a pose near pi lies on the geodesic."""
    R0 = g.so3_exp(_unit(ax0) * (np.pi - gap))
    dphi = _unit(ax_step) * step
    T = np.stack([g.make_pose(R0, np.zeros(3)), g.make_pose(R0 @ g.so3_exp(dphi), np.ones(3))])
    out = g.interpolate_poses(np.array([0.0, 1.0]), T, np.array([alpha]))[0]
    assert np.allclose(out[:3, :3], R0 @ g.so3_exp(alpha * dphi), atol=1e-12)
    assert np.allclose(out[:3, 3], np.full(3, alpha), atol=1e-12)
