"""The correlated (Gauss-Markov) model of learned relative-pose errors (graph.learned_error_correlation)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from graph_truth import gnss_fixes, make_truth, perturbed_init, pose_errors

from graphs.config import GraphConfig, SolverKind
from graphs.incremental import IncrementalSmoother
from graphs.initial_state import InitialState
from graphs.smoother import run_smoother
from graphs.types import RelativePoseMeasurement
from hybrid.constants import GRAVITY_MPS2
from hybrid.geometry import make_pose, se3_exp

US = 1_000_000
DT_US = 250_000


def _line(errors: np.ndarray, cov: np.ndarray) -> list[RelativePoseMeasurement]:
    """Relative poses 2 m forward along x per 0.25 s, each perturbed by ``errors[k]`` [rot, trans]."""
    out = []
    for k, xi in enumerate(errors):
        T = make_pose(np.eye(3), [2.0, 0.0, 0.0]) @ se3_exp(xi)
        out.append(RelativePoseMeasurement(k * DT_US, (k + 1) * DT_US, T, cov, i=k, j=k + 1))
    return out


def test_final_pose_variance_is_the_sum_of_the_correlated_frame_errors():
    """Poses only, straight line: the marginal variance of the last position along x is the
    variance of the sum of the frame errors, N (1 - c) s^2 + c s^2 sum_kl phi^|k - l| (closed
    form of a white + first-order Gauss-Markov error); independent factors give N s^2."""
    n, s, c, tau = 40, 0.1, 0.8, 1.5
    cov = np.diag(np.r_[np.full(3, 1e-3), np.full(3, s)] ** 2)
    rel = _line(np.zeros((n, 6)), cov)
    t_us = np.arange(n + 1) * DT_US
    init = InitialState.make(0, np.eye(4))
    phi = np.exp(-DT_US / US / tau)
    k = np.arange(n)
    expected = n * (1 - c) * s**2 + c * s**2 * np.sum(phi ** np.abs(k[:, None] - k[None, :]))
    prior_var = GraphConfig().prior_pos_sigma_m ** 2
    for solver in (SolverKind.BATCH, SolverKind.INCREMENTAL):
        cfg = GraphConfig(solver=solver, learned_error_correlation=c, learned_error_time_constant_s=tau)
        res = run_smoother(t_us, rel, None, [], init, cfg, 0.0)
        np.testing.assert_allclose(res.cov_rot_trans[-1, 3, 3], expected + prior_var, rtol=1e-3)
        np.testing.assert_allclose(res.T_w_b[-1, 0, 3], 2.0 * n, atol=1e-9)
    white = run_smoother(t_us, rel, None, [], init, GraphConfig(solver=SolverKind.BATCH), 0.0)
    np.testing.assert_allclose(white.cov_rot_trans[-1, 3, 3], n * s**2 + prior_var, rtol=1e-3)
    assert expected > 5 * n * s**2  # the point: correlation makes the sum far less certain


def test_correlated_errors_make_the_trajectory_consistent():
    """Monte Carlo: frame errors drawn from the white + Gauss-Markov process. The last pose's
    NEES against the smoother's marginal is ~3 (x, y, yaw move) with the model and many times
    that with independent factors, although both use the same per-frame covariance."""
    n, c, tau = 60, 0.9, 2.0
    sig = np.array([1e-3, 1e-3, 5e-3, 0.05, 0.05, 1e-3])
    cov = np.diag(sig**2)
    phi = np.exp(-DT_US / US / tau)
    rng = np.random.default_rng(7)
    t_us = np.arange(n + 1) * DT_US
    init = InitialState.make(0, np.eye(4))
    nees = {True: [], False: []}
    for _ in range(40):
        e = np.zeros((n, 6))
        gm = rng.normal(0, 1, 6) * sig * np.sqrt(c)
        for k in range(n):
            if k:
                gm = phi * gm + rng.normal(0, 1, 6) * sig * np.sqrt(c * (1 - phi**2))
            e[k] = gm + rng.normal(0, 1, 6) * sig * np.sqrt(1 - c)
        rel = _line(e, cov)
        T_true = make_pose(np.eye(3), [2.0 * n, 0.0, 0.0])
        for modelled in (True, False):
            cfg = GraphConfig(solver=SolverKind.BATCH, learned_error_correlation=c if modelled else 0.0,
                              learned_error_time_constant_s=tau)
            res = run_smoother(t_us, rel, None, [], init, cfg, 0.0)
            err = pose_errors(res.T_w_b[-1:], T_true[None])[0]
            axes = [2, 3, 4]  # yaw, x, y: the errors that matter here
            P = res.cov_rot_trans[-1][np.ix_(axes, axes)]
            nees[modelled].append(float(err[axes] @ np.linalg.solve(P, err[axes])))
    assert 1.5 < np.mean(nees[True]) < 5.0, np.mean(nees[True])
    assert np.mean(nees[False]) > 4 * np.mean(nees[True]), (np.mean(nees[False]), np.mean(nees[True]))


def test_with_imu_and_gnss_batch_and_incremental_agree():
    cfg = GraphConfig(learned_error_correlation=0.7, learned_error_time_constant_s=1.0)
    truth = make_truth(10.0, cfg, seed=41)
    init = perturbed_init(truth, cfg, seed=42)
    fixes = gnss_fixes(truth, 1.0, 1.5, seed=43)
    batch = run_smoother(truth.t_us, truth.rel, truth.imu, fixes, init,
                         dataclasses.replace(cfg, solver=SolverKind.BATCH), GRAVITY_MPS2)
    incr = run_smoother(truth.t_us, truth.rel, truth.imu, fixes, init,
                        dataclasses.replace(cfg, isam2_extra_updates=1), GRAVITY_MPS2)
    np.testing.assert_allclose(incr.T_w_b[:, :3, 3], batch.T_w_b[:, :3, 3], atol=0.01)
    assert np.max(np.linalg.norm(batch.T_w_b[:, :3, 3] - truth.T_w_b[:, :3, 3], axis=1)) < 1.0
    sig_i = np.sqrt(np.diagonal(incr.cov_rot_trans, axis1=1, axis2=2))
    sig_b = np.sqrt(np.diagonal(batch.cov_rot_trans, axis1=1, axis2=2))
    np.testing.assert_allclose(sig_i, sig_b, rtol=0.05)


def test_fixed_lag_and_a_gap_without_relative_pose():
    """Fixed lag marginalises old error states; an interval without relative pose (IMU only)
    lengthens the link between the error states around it."""
    cfg = GraphConfig(fixed_lag_s=1.5, learned_error_correlation=0.5)
    truth = make_truth(6.0, cfg, seed=51)
    init = perturbed_init(truth, cfg, seed=52)
    lag = IncrementalSmoother(cfg, GRAVITY_MPS2, init)
    for k in range(1, truth.t_us.size):
        rel = None if 8 <= k < 12 else truth.rel[k - 1]
        est = lag.add_state(int(truth.t_us[k]), rel, truth.imu)
        assert np.all(np.isfinite(est.cov_rot_trans))
    res = lag.result()
    assert np.max(np.linalg.norm(res.T_w_b[:, :3, 3] - truth.T_w_b[:, :3, 3], axis=1)) < 1.0


@pytest.mark.parametrize("bad, match", [
    ({"learned_error_correlation": 1.0}, r"graph.learned_error_correlation: expected a number in \[0, 1\), got 1.0"),
    ({"learned_error_correlation": -0.1}, r"got -0.1"),
    ({"learned_error_time_constant_s": 0.0}, r"graph.learned_error_time_constant_s: expected a finite number > 0"),
])
def test_bad_settings_raise(bad, match):
    with pytest.raises(ValueError, match=match):
        GraphConfig(**bad)
