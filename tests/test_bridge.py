"""hybrid/bridge.py: network [t, rpy] (radar) <-> GTSAM [rot, trans] (body), both ways."""
from __future__ import annotations

import numpy as np
import pytest

from hybrid.bridge import (adjoint, swap_blocks, measurement_to_network, network_cov_to_tangent,
                           network_to_measurement, tangent_cov_to_network, vec_to_tangent_jacobian)
from hybrid.errors import GraphError
from hybrid.geometry import inverse, make_pose, se3_exp, se3_log, vec_to_pose

# Boreas-like extrinsic: radar x forward, y right, z down; body x right, y forward, z up.
R_B_R = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
T_B_R = make_pose(R_B_R @ vec_to_pose(np.r_[0, 0, 0, 0.01, -0.02, 0.03])[:3, :3], np.r_[0.1, 0.5, 1.8])
# A typical 4 Hz relative pose of the radar: 2.5 m forward, a little yaw.
POSE_R = np.array([2.5, 0.05, -0.02, 0.004, -0.006, 0.03])


def _cov(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(6, 6)) * np.r_[0.05, 0.05, 0.02, 2e-3, 2e-3, 5e-3][:, None]
    return A @ A.T + np.diag(np.r_[1e-4, 1e-4, 1e-4, 1e-7, 1e-7, 1e-7])


@pytest.mark.parametrize("pose", [np.zeros(6), POSE_R, np.array([-1.0, 3.0, 0.5, 0.4, -0.7, 2.5])])
def test_jacobian_matches_numerical(pose):
    T_m_inv = inverse(vec_to_pose(pose))
    h = 1e-6
    J_num = np.zeros((6, 6))
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        J_num[:, k] = (se3_log(T_m_inv @ vec_to_pose(pose + d)) - se3_log(T_m_inv @ vec_to_pose(pose - d))) / (2 * h)
    np.testing.assert_allclose(vec_to_tangent_jacobian(pose), J_num, atol=1e-8)


def test_adjoint_moves_a_perturbation_across_frames():
    xi = np.array([0.01, -0.02, 0.03, 0.1, 0.2, -0.3])
    lhs = T_B_R @ se3_exp(xi) @ inverse(T_B_R)
    np.testing.assert_allclose(lhs, se3_exp(adjoint(T_B_R) @ xi), atol=1e-12)


def test_diagonal_covariance_is_permuted_at_identity():
    sig = np.array([0.1, 0.2, 0.3, 0.01, 0.02, 0.03])  # [t, rpy]
    meas = network_to_measurement(np.zeros(6), np.diag(sig**2), np.eye(4), 0, 250_000)
    np.testing.assert_allclose(meas.cov_rot_trans, np.diag(np.r_[sig[3:], sig[:3]] ** 2), atol=1e-15)
    np.testing.assert_allclose(meas.T_i_j, np.eye(4), atol=1e-15)


def test_pose_is_conjugated_into_the_body_frame():
    meas = network_to_measurement(POSE_R, _cov(0), T_B_R, 0, 250_000, i=3, j=4)
    np.testing.assert_allclose(meas.T_i_j, T_B_R @ vec_to_pose(POSE_R) @ inverse(T_B_R), atol=1e-12)
    # Forward motion of the radar (x) is forward motion of the body (y).
    assert meas.T_i_j[1, 3] == pytest.approx(2.5, abs=0.1)
    assert (meas.t0_us, meas.t1_us, meas.i, meas.j) == (0, 250_000, 3, 4)


@pytest.mark.parametrize("seed", [0, 1])
def test_round_trip_network_gtsam_network(seed):
    cov = _cov(seed)
    meas = network_to_measurement(POSE_R, cov, T_B_R, 0, 250_000)
    pose_back, cov_back = measurement_to_network(meas.T_i_j, meas.cov_rot_trans, T_B_R)
    np.testing.assert_allclose(pose_back, POSE_R, atol=1e-12)
    np.testing.assert_allclose(cov_back, cov, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(tangent_cov_to_network(POSE_R, network_cov_to_tangent(POSE_R, cov)), cov,
                               rtol=1e-9, atol=1e-15)


def test_monte_carlo_tangent_covariance():
    """Sampled [t, rpy] perturbations, pushed through the body-frame between-factor error, have
    the predicted covariance."""
    rng = np.random.default_rng(7)
    cov = _cov(3) * 0.25
    meas = network_to_measurement(POSE_R, cov, T_B_R, 0, 250_000)
    T_meas_inv = inverse(meas.T_i_j)
    L = np.linalg.cholesky(cov)
    xs = []
    for _ in range(4000):
        T_b = T_B_R @ vec_to_pose(POSE_R + L @ rng.normal(size=6)) @ inverse(T_B_R)
        xs.append(se3_log(T_meas_inv @ T_b))
    emp = np.cov(np.array(xs).T)
    sig = np.sqrt(np.diag(meas.cov_rot_trans))
    # Correlation-scaled comparison: sampling error ~ 1/sqrt(4000) ~ 0.016.
    np.testing.assert_allclose(emp / np.outer(sig, sig), meas.cov_rot_trans / np.outer(sig, sig), atol=0.06)


def test_nan_network_output_raises():
    with pytest.raises(GraphError, match="NaN"):
        network_to_measurement(np.r_[np.nan, 0, 0, 0, 0, 0], np.eye(6), T_B_R, 0, 1)


def test_non_pd_covariance_raises():
    bad = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, -1e-3])
    with pytest.raises(GraphError, match="positive-definite"):
        network_to_measurement(POSE_R, bad, T_B_R, 0, 250_000)


def test_wrong_shape_raises():
    with pytest.raises(GraphError, match=r"expected shape \(6, 6\)"):
        network_to_measurement(POSE_R, np.eye(5), T_B_R, 0, 250_000)


def test_bad_stamps_raise():
    with pytest.raises(GraphError, match="t1_us > t0_us"):
        network_to_measurement(POSE_R, _cov(0), T_B_R, 250_000, 250_000)


def test_gimbal_lock_raises_on_the_way_back():
    with pytest.raises(GraphError, match="gimbal lock"):
        tangent_cov_to_network(np.r_[0, 0, 0, 0, np.pi / 2, 0], np.eye(6))


# --- real Boreas motion (shared/boreas-demo): bridge + smoother end to end ------------------

def _real_radar_motion(boreas_demo, n: int = 161, start: int = 1000):
    from hybrid.data.calib import read_calibration
    from hybrid.data.poses import read_pose_csv

    seq = boreas_demo / "gt" / "boreas-2021-08-05-13-34"
    T_b_r = read_calibration(seq / "calib").T_applanix_radar
    radar = read_pose_csv(seq / "applanix" / "radar_poses.csv")
    T_enu_r = radar.T_enu_sensor[start:start + n]
    return radar.t_us[start:start + n], T_enu_r, T_enu_r @ inverse(T_b_r), T_b_r


SIG_NET = np.array([0.05, 0.03, 0.02, 1e-3, 1e-3, 3e-3])  # [t m, rpy rad] per 4 Hz frame


def test_real_radar_relative_poses_compose_to_the_body_trajectory(boreas_demo):
    """40 s of real Boreas radar ground truth through the bridge: the smoothed body trajectory
    is the Applanix one, ``T_enu_radar @ inv(T_applanix_radar)``."""
    from graphs.config import GraphConfig, SolverKind
    from graphs.batch import BatchSmoother
    from graphs.initial_state import InitialState
    from hybrid.geometry import pose_to_vec

    t_us, T_enu_r, T_enu_b, T_b_r = _real_radar_motion(boreas_demo)
    rel = [network_to_measurement(pose_to_vec(inverse(T_enu_r[k]) @ T_enu_r[k + 1]), np.diag(SIG_NET**2),
                                  T_b_r, int(t_us[k]), int(t_us[k + 1]), k, k + 1) for k in range(len(t_us) - 1)]
    res = BatchSmoother(GraphConfig(solver=SolverKind.BATCH), 0.0).solve(
        t_us, rel, None, [], InitialState.make(int(t_us[0]), T_enu_b[0]))
    np.testing.assert_allclose(res.T_w_b, T_enu_b, atol=1e-6)


def test_real_motion_network_noise_gives_consistent_marginals(boreas_demo):
    """Noise drawn in the network's [t, rpy] space, mapped by the bridge, smoothed with 1 Hz
    GNSS: the marginal pose covariances are consistent (mean NEES over 6 seeds in [3, 12])."""
    from graphs.config import GraphConfig, SolverKind
    from graphs.batch import BatchSmoother
    from graphs.initial_state import InitialState
    from graphs.types import GnssFix
    from hybrid.geometry import pose_to_vec
    from hybrid.nees import nees

    t_us, T_enu_r, T_enu_b, T_b_r = _real_radar_motion(boreas_demo)
    cfg = GraphConfig(solver=SolverKind.BATCH)
    values = []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        rel = [network_to_measurement(pose_to_vec(inverse(T_enu_r[k]) @ T_enu_r[k + 1]) + SIG_NET * rng.normal(size=6),
                                      np.diag(SIG_NET**2), T_b_r, int(t_us[k]), int(t_us[k + 1]), k, k + 1)
               for k in range(len(t_us) - 1)]
        fixes = [GnssFix(int(t_us[k]), T_enu_b[k, :3, 3] + rng.normal(0, 1.5, 3), np.full(3, 1.5))
                 for k in range(0, len(t_us), 4)]
        res = BatchSmoother(cfg, 0.0).solve(t_us, rel, None, fixes, InitialState.make(int(t_us[0]), T_enu_b[0]))
        err = np.array([se3_log(inverse(a) @ b) for a, b in zip(res.T_w_b, T_enu_b)])
        values.append(nees(err, res.cov_rot_trans))
    assert 3.0 <= np.mean(values) <= 12.0, np.mean(values)


def test_swap_blocks_is_the_identity_pose_jacobian_and_its_own_inverse():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(6, 6))
    cov = A @ A.T + 6 * np.eye(6)  # [t, r]
    swapped = swap_blocks(cov)
    np.testing.assert_array_equal(swapped[:3, :3], cov[3:, 3:])  # rot block first
    np.testing.assert_array_equal(swapped[:3, 3:], cov[3:, :3])
    np.testing.assert_array_equal(swap_blocks(swapped), cov)
    # at the identity pose the first-order map [t, rpy] -> [omega, v] is exactly this permutation
    np.testing.assert_allclose(network_cov_to_tangent(np.zeros(6), cov), swapped, atol=1e-12)
