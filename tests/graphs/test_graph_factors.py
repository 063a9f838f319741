"""graphs/factors.py: tiny graphs with known answers."""
from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import X

from graphs import factors
from graphs.config import GraphConfig, RobustKernel
from graphs.batch import BatchSmoother
from graphs.incremental import IncrementalSmoother
from graphs.initial_state import InitialState
from graphs.types import RelativePoseMeasurement
from hybrid.geometry import make_pose, rot_z

SIG0 = np.array([0.01, 0.02, 0.03, 0.1, 0.2, 0.3])  # prior [rot rad, trans m]
SIG_STEP = np.array([0.004, 0.005, 0.006, 0.05, 0.06, 0.07])


def _chain_inputs():
    """3 poses 2 m apart along x, identity rotations (the 1-D-like case)."""
    t_us = np.array([0, 250_000, 500_000])
    step = make_pose(np.eye(3), [2.0, 0.0, 0.0])
    rel = [RelativePoseMeasurement(int(t_us[k]), int(t_us[k + 1]), step, np.diag(SIG_STEP**2)) for k in range(2)]
    return t_us, rel


def test_three_pose_chain_batch_known_answer():
    _, rel = _chain_inputs()
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    factors.add_pose_prior(graph, 0, np.eye(4), SIG0)
    for k, m in enumerate(rel):
        factors.add_between(graph, k, k + 1, m.T_i_j, m.cov_rot_trans)
    for k in range(3):
        values.insert(X(k), gtsam.Pose3(make_pose(rot_z(0.1 * k), [1.5 * k, 0.3, 0.0])))
    result = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
    marg = gtsam.Marginals(graph, result)
    for k in range(3):
        np.testing.assert_allclose(result.atPose3(X(k)).matrix(), make_pose(np.eye(3), [2.0 * k, 0, 0]), atol=1e-9)
        cov = marg.marginalCovariance(X(k))
        # Rotation variances and the along-track (x) variance add up along the chain; the
        # lever arm couples rotation only into y and z.
        np.testing.assert_allclose(np.diag(cov)[[0, 1, 2, 3]], SIG0[[0, 1, 2, 3]] ** 2 + k * SIG_STEP[[0, 1, 2, 3]] ** 2,
                                   rtol=1e-9)
    # y of X(2): prior y + steps y + yaw uncertainty times the 4 m and 2 m lever arms.
    cov2 = marg.marginalCovariance(X(2))
    var_y = SIG0[4] ** 2 + 2 * SIG_STEP[4] ** 2 + 4.0**2 * SIG0[2] ** 2 + 2.0**2 * SIG_STEP[2] ** 2
    assert cov2[4, 4] == pytest.approx(var_y, rel=1e-9)


@pytest.mark.parametrize("solver", ["batch", "incremental"])
def test_three_pose_chain_through_the_smoothers(solver):
    cfg = GraphConfig(prior_rot_sigma_rad=0.01, prior_pos_sigma_m=0.1)
    sig0 = np.r_[np.full(3, 0.01), np.full(3, 0.1)]
    t_us, rel = _chain_inputs()
    init = InitialState.make(0, np.eye(4))
    if solver == "batch":
        res = BatchSmoother(cfg, 0.0).solve(t_us, rel, None, [], init)
    else:
        sm = IncrementalSmoother(cfg, 0.0, init, use_imu=False)
        for k in (1, 2):
            est = sm.add_state(int(t_us[k]), rel[k - 1])
            np.testing.assert_allclose(est.T_w_b[:3, 3], [2.0 * k, 0, 0], atol=1e-9)
        res = sm.result()
    assert np.all(np.isnan(res.vel_w)) and np.all(np.isnan(res.bias))
    for k in range(3):
        np.testing.assert_allclose(res.T_w_b[k][:3, 3], [2.0 * k, 0, 0], atol=1e-9)
        np.testing.assert_allclose(res.cov_rot_trans[k][3, 3], sig0[3] ** 2 + k * SIG_STEP[3] ** 2, rtol=1e-6)


def test_robust_kernel_rejects_an_outlier():
    """Two agreeing 1 m measurements and one 11 m outlier: L2 averages (4.33 m), Cauchy does not."""
    def solve(kernel):
        graph = gtsam.NonlinearFactorGraph()
        factors.add_pose_prior(graph, 0, np.eye(4), np.full(6, 1e-3))
        for dx in (1.0, 1.0, 11.0):
            factors.add_between(graph, 0, 1, make_pose(np.eye(3), [dx, 0, 0]), np.eye(6) * 0.1**2, kernel, 1.0)
        values = gtsam.Values()
        values.insert(X(0), gtsam.Pose3())
        values.insert(X(1), gtsam.Pose3(make_pose(np.eye(3), [1.0, 0, 0])))
        return gtsam.LevenbergMarquardtOptimizer(graph, values).optimize().atPose3(X(1)).translation()[0]

    assert solve(RobustKernel.NONE) == pytest.approx(13.0 / 3.0, abs=1e-6)
    assert solve(RobustKernel.CAUCHY) == pytest.approx(1.0, abs=0.01)
    assert 1.0 < solve(RobustKernel.HUBER) < 13.0 / 3.0


def test_gnss_with_lever_arm_known_answer():
    """Pose free in translation, rotation fixed at 90 deg yaw: the antenna at arm (0, 1, 0)
    sits at +x of the body origin, so the body must be 1 m to -x of the fix."""
    graph = gtsam.NonlinearFactorGraph()
    R = rot_z(np.pi / 2)
    factors.add_pose_prior(graph, 0, make_pose(R, [0, 0, 0]), np.r_[np.full(3, 1e-6), np.full(3, 1e3)])
    factors.add_gnss(graph, 0, np.array([5.0, 5.0, 1.0]), np.full(3, 0.01), np.array([0.0, 1.0, 0.0]))
    values = gtsam.Values()
    values.insert(X(0), gtsam.Pose3())
    pose = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize().atPose3(X(0))
    np.testing.assert_allclose(pose.translation(), [6.0, 5.0, 1.0], atol=1e-4)


def test_interpolated_gnss_jacobians_match_numerical():
    graph = gtsam.NonlinearFactorGraph()
    arm = np.array([0.3, 1.2, 1.5])
    factors.add_gnss_interpolated(graph, 0, 1, 0.3, np.array([1.0, 2.0, 3.0]), np.ones(3), arm)
    factor = graph.at(0)
    values = gtsam.Values()
    P0 = gtsam.Pose3(make_pose(rot_z(0.4), [0.5, 1.0, 2.0]))
    P1 = gtsam.Pose3(make_pose(rot_z(0.5), [2.5, 1.5, 2.2]))
    values.insert(X(0), P0)
    values.insert(X(1), P1)
    A = factor.linearize(values).jacobian()[0]  # whitened, sigma = 1: the plain Jacobian
    h = 1e-6
    for n, (key, pose) in enumerate(((X(0), P0), (X(1), P1))):
        for c in range(6):
            d = np.zeros(6)
            d[c] = h
            vp, vm = gtsam.Values(values), gtsam.Values(values)
            vp.update(key, pose.retract(d))
            vm.update(key, pose.retract(-d))
            num = (factor.unwhitenedError(vp) - factor.unwhitenedError(vm)) / (2 * h)
            np.testing.assert_allclose(A[:, 6 * n + c], num, atol=1e-6)


def test_between_with_non_pd_covariance_raises():
    graph = gtsam.NonlinearFactorGraph()
    with pytest.raises(ValueError, match=r"between X\(0\)-X\(1\) cov_rot_trans: expected a positive-definite"):
        factors.add_between(graph, 0, 1, np.eye(4), -np.eye(6))


def test_prior_with_zero_sigma_raises():
    graph = gtsam.NonlinearFactorGraph()
    with pytest.raises(ValueError, match=r"pose prior X\(0\) sigmas \[rad, m\]: expected sigmas > 0"):
        factors.add_pose_prior(graph, 0, np.eye(4), np.r_[np.zeros(3), np.ones(3)])


def test_interpolated_gnss_alpha_out_of_range_raises():
    with pytest.raises(ValueError, match=r"expected alpha in \[0, 1\], got 1.5"):
        factors.add_gnss_interpolated(gtsam.NonlinearFactorGraph(), 0, 1, 1.5, np.zeros(3), np.ones(3))
