"""graphs/smoother.py (batch.py, incremental.py): IMU propagation, perturbed ground truth, GNSS, batch vs incremental."""
from __future__ import annotations

import dataclasses

import gtsam
import numpy as np
import pytest
from graph_truth import gnss_fixes, make_truth, perturbed_init, pose_errors

from graphs.config import GnssAttach, GraphConfig, SolverKind
from graphs.imu import make_preintegration_params, preintegrate
from graphs.batch import BatchSmoother
from graphs.incremental import IncrementalSmoother
from graphs.initial_state import InitialState
from graphs.smoother import run_smoother
from graphs.types import GnssFix, ImuSamples, RelativePoseMeasurement
from hybrid.constants import GRAVITY_MPS2
from hybrid.geometry import compose_relative, make_pose
from hybrid.kitti import kitti_metrics
from hybrid.nees import nees
from hybrid.trajectory import Trajectory

CFG = GraphConfig()


def test_imu_only_propagation_over_1s_matches_predict():
    truth = make_truth(1.0, CFG, seed=3)
    init = InitialState.make(0, truth.T_w_b[0], truth.vel_w[0], np.zeros(6))
    sm = IncrementalSmoother(CFG, GRAVITY_MPS2, init)
    est = sm.add_state(1_000_000, None, truth.imu)
    pim = preintegrate(truth.imu, 0, 1_000_000, np.zeros(6), make_preintegration_params(CFG, GRAVITY_MPS2))
    nav = pim.predict(gtsam.NavState(gtsam.Pose3(init.T_w_b), init.vel_w), gtsam.imuBias.ConstantBias())
    np.testing.assert_allclose(est.T_w_b, nav.pose().matrix(), atol=1e-6)
    np.testing.assert_allclose(est.vel_w, nav.velocity(), atol=1e-6)
    # Only the prior and the IMU constrain it: its uncertainty exceeds the prior's.
    assert np.all(np.diag(est.cov_rot_trans)[3:] > CFG.prior_pos_sigma_m**2)


def test_stationary_imu_with_gravity_stays_put():
    t = np.arange(0, 2_000_001, 5000, dtype=np.int64)
    imu = ImuSamples(t, np.tile([0.0, 0.0, GRAVITY_MPS2], (t.size, 1)), np.zeros((t.size, 3)))
    sm = IncrementalSmoother(CFG, GRAVITY_MPS2, InitialState.make(0, np.eye(4)))
    for k in range(1, 9):
        est = sm.add_state(250_000 * k, None, imu)
    np.testing.assert_allclose(est.T_w_b, np.eye(4), atol=1e-9)
    np.testing.assert_allclose(est.vel_w, 0.0, atol=1e-9)


def _open_loop(truth, init):
    return compose_relative(init.T_w_b, np.array([m.T_i_j for m in truth.rel]))


def test_perturbed_ground_truth_smoothing_beats_open_loop():
    """600 m curved drive: relative + IMU smoothing has a lower KITTI t_err than composing the
    relative poses open loop."""
    cfg = dataclasses.replace(CFG, solver=SolverKind.BATCH)
    truth = make_truth(60.0, cfg, seed=8)
    init = perturbed_init(truth, cfg, seed=9)
    res = BatchSmoother(cfg, GRAVITY_MPS2).solve(truth.t_us, truth.rel, truth.imu, [], init)
    gt = Trajectory(truth.t_us, truth.T_w_b)
    t_err_sm = kitti_metrics(gt, Trajectory(res.t_us, res.T_w_b)).t_err_pct
    t_err_ol = kitti_metrics(gt, Trajectory(truth.t_us, _open_loop(truth, init))).t_err_pct
    assert t_err_sm < 0.7 * t_err_ol, (t_err_sm, t_err_ol)


def test_marginal_covariances_are_consistent():
    """Average NEES of the marginal pose covariances over 6 seeded runs is within [0.5, 2] x 6."""
    cfg = dataclasses.replace(CFG, solver=SolverKind.BATCH)
    values = []
    for seed in range(6):
        truth = make_truth(10.0, cfg, seed=10 + seed)
        init = perturbed_init(truth, cfg, seed=100 + seed)
        res = BatchSmoother(cfg, GRAVITY_MPS2).solve(truth.t_us, truth.rel, truth.imu, [], init)
        values.append(nees(pose_errors(res.T_w_b, truth.T_w_b), res.cov_rot_trans))
    assert 0.5 * 6 <= np.mean(values) <= 2.0 * 6, np.mean(values)


@pytest.mark.parametrize("attach", [GnssAttach.NEAREST_STATE, GnssAttach.INTERPOLATED])
def test_gnss_pulls_a_drifting_trajectory(attach):
    """Noisy odometry (4x the default covariance) without IMU drifts several metres over 600 m;
    1 Hz fixes with 1.5 m noise (through a lever arm) bring it within the GNSS noise."""
    arm = np.array([0.0, 1.0, 1.5])
    cfg = GraphConfig(solver=SolverKind.BATCH, gnss_attach=attach, gnss_lever_arm_m=tuple(arm),
                      prior_pos_sigma_m=10.0, prior_rot_sigma_rad=0.05)
    truth = make_truth(60.0, cfg, seed=5, rel_cov_scale=4.0)
    offset = 0.0 if attach is GnssAttach.NEAREST_STATE else 0.1  # fixes between states
    fixes = gnss_fixes(truth, 1.0, 1.5, seed=6, offset_s=offset, lever_arm_b=arm)
    init = InitialState.make(0, truth.T_w_b[0])
    open_loop = _open_loop(truth, init)
    rmse_ol = np.sqrt(np.mean(np.sum((open_loop[:, :3, 3] - truth.T_w_b[:, :3, 3]) ** 2, axis=1)))
    res = BatchSmoother(cfg, GRAVITY_MPS2).solve(truth.t_us, truth.rel, None, fixes, init)
    rmse = np.sqrt(np.mean(np.sum((res.T_w_b[:, :3, 3] - truth.T_w_b[:, :3, 3]) ** 2, axis=1)))
    assert rmse_ol > 5.0, rmse_ol
    assert rmse <= 1.5, rmse


def test_batch_and_incremental_agree():
    cfg = GraphConfig()
    truth = make_truth(15.0, cfg, seed=21)
    init = perturbed_init(truth, cfg, seed=22)
    fixes = gnss_fixes(truth, 1.0, 1.5, seed=23)
    batch = run_smoother(truth.t_us, truth.rel, truth.imu, fixes, init,
                         dataclasses.replace(cfg, solver=SolverKind.BATCH), GRAVITY_MPS2)
    incr = run_smoother(truth.t_us, truth.rel, truth.imu, fixes, init,
                        dataclasses.replace(cfg, solver=SolverKind.INCREMENTAL, isam2_extra_updates=1),
                        GRAVITY_MPS2)
    # Stated tolerance: 1 cm, 1 mrad, 1 cm/s, and 5 % on the marginal sigmas.
    np.testing.assert_allclose(incr.T_w_b[:, :3, 3], batch.T_w_b[:, :3, 3], atol=0.01)
    assert np.max(np.abs(pose_errors(incr.T_w_b, batch.T_w_b)[:, :3])) < 1e-3
    np.testing.assert_allclose(incr.vel_w, batch.vel_w, atol=0.01)
    sig_i = np.sqrt(np.diagonal(incr.cov_rot_trans, axis1=1, axis2=2))
    sig_b = np.sqrt(np.diagonal(batch.cov_rot_trans, axis1=1, axis2=2))
    np.testing.assert_allclose(sig_i, sig_b, rtol=0.05)


def test_fixed_lag_smoother_tracks_the_full_one():
    # a surveyed start (drawn from the 1 mrad prior around the truth): its tilt is known
    cfg = GraphConfig(fixed_lag_s=2.0, prior_tilt_sigma_rad=None)
    truth = make_truth(8.0, cfg, seed=31)
    init = perturbed_init(truth, cfg, seed=32)
    full = IncrementalSmoother(dataclasses.replace(cfg, fixed_lag_s=0.0), GRAVITY_MPS2, init)
    lag = IncrementalSmoother(cfg, GRAVITY_MPS2, init)
    for k in range(1, truth.t_us.size):
        a = full.add_state(int(truth.t_us[k]), truth.rel[k - 1], truth.imu)
        b = lag.add_state(int(truth.t_us[k]), truth.rel[k - 1], truth.imu)
        # The newest state is the filtered estimate in both; marginalisation changes it little.
        np.testing.assert_allclose(b.T_w_b[:3, 3], a.T_w_b[:3, 3], atol=0.05)
    res = lag.result()
    assert len(res) == truth.t_us.size and np.all(np.isfinite(res.cov_rot_trans))
    assert np.max(np.linalg.norm(res.T_w_b[:, :3, 3] - truth.T_w_b[:, :3, 3], axis=1)) < 1.0


def test_imu_bridges_missing_relative_poses():
    """1.5 s without odometry: IMU-only propagation keeps every estimate consistent with its
    covariance (NEES below the 99.9 % chi-square bound for 6 dof), uncertainty grows in the gap."""
    cfg = GraphConfig()
    truth = make_truth(6.0, cfg, seed=41)
    init = perturbed_init(truth, cfg, seed=42)
    sm = IncrementalSmoother(cfg, GRAVITY_MPS2, init)
    sigma_pos = []
    for k in range(1, truth.t_us.size):
        rel = None if 8 <= k < 14 else truth.rel[k - 1]
        est = sm.add_state(int(truth.t_us[k]), rel, truth.imu)
        e = pose_errors(est.T_w_b[None], truth.T_w_b[k][None])[0]
        assert e @ np.linalg.solve(est.cov_rot_trans, e) < 22.46
        assert np.linalg.norm(e[3:]) < 1.0
        sigma_pos.append(np.sqrt(np.trace(est.cov_rot_trans[3:, 3:])))
    assert np.all(np.diff(sigma_pos[6:13]) > 0)  # states 7..13: growing while IMU-only
    assert sigma_pos[13] < sigma_pos[12]  # odometry is back


# --- bad inputs -------------------------------------------------------------------------------

def _rel(t0, t1, **kw):
    return RelativePoseMeasurement(t0, t1, make_pose(np.eye(3), [2.0, 0, 0]), np.eye(6) * 1e-4, **kw)


def test_non_increasing_state_stamps_raise():
    with pytest.raises(ValueError, match=r"state t_us: expected strictly increasing stamps"):
        BatchSmoother(CFG, 0.0).solve(np.array([0, 250_000, 250_000]), [_rel(0, 250_000)], None, [],
                                      InitialState.make(0, np.eye(4)))


def test_state_without_relative_pose_or_imu_raises_batch():
    with pytest.raises(ValueError, match=r"state 2 at t=500000 us has neither a relative pose nor IMU"):
        BatchSmoother(CFG, 0.0).solve(np.array([0, 250_000, 500_000]), [_rel(0, 250_000)], None, [],
                                      InitialState.make(0, np.eye(4)))


def test_state_without_relative_pose_or_imu_raises_incremental():
    sm = IncrementalSmoother(CFG, 0.0, InitialState.make(0, np.eye(4)), use_imu=False)
    with pytest.raises(ValueError, match="neither a relative pose nor IMU"):
        sm.add_state(250_000)


def test_add_state_going_back_in_time_raises():
    sm = IncrementalSmoother(CFG, 0.0, InitialState.make(0, np.eye(4)), use_imu=False)
    sm.add_state(250_000, _rel(0, 250_000))
    with pytest.raises(ValueError, match=r"expected t_us > latest state t=250000 us, got 100000 us"):
        sm.add_state(100_000, _rel(0, 100_000))


def test_relative_pose_with_mismatching_stamps_raises():
    sm = IncrementalSmoother(CFG, 0.0, InitialState.make(0, np.eye(4)), use_imu=False)
    with pytest.raises(ValueError, match=r"does not span the states \[0, 250000\] us"):
        sm.add_state(250_000, _rel(0, 300_000))


def test_unmatched_relative_pose_raises_batch():
    with pytest.raises(ValueError, match=r"relative pose #1 \[250000, 400000\] us: no matching states"):
        BatchSmoother(CFG, 0.0).solve(np.array([0, 250_000, 500_000]),
                                      [_rel(0, 250_000), _rel(250_000, 400_000)], None, [],
                                      InitialState.make(0, np.eye(4)))


def test_gnss_outside_the_new_interval_raises():
    sm = IncrementalSmoother(CFG, 0.0, InitialState.make(0, np.eye(4)), use_imu=False)
    fix = GnssFix(600_000, np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match=r"GNSS fix at t=600000 us outside the new interval \[0, 250000\] us"):
        sm.add_state(250_000, _rel(0, 250_000), gnss_fixes=[fix])


def test_nan_initial_pose_raises():
    T = np.eye(4)
    T[1, 3] = np.nan
    with pytest.raises(ValueError, match="initial pose T_w_b: expected finite values"):
        InitialState.make(0, T)


def test_imu_given_to_a_pose_only_smoother_raises():
    sm = IncrementalSmoother(CFG, 0.0, InitialState.make(0, np.eye(4)), use_imu=False)
    imu = ImuSamples(np.array([0, 250_000]), np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="use_imu=False"):
        sm.add_state(250_000, _rel(0, 250_000), imu)


def test_imu_dropout_is_bridged_by_random_walk_factors():
    """No IMU samples over 1 s (4 intervals): odometry carries the pose, velocity and bias are
    bridged, and the IMU constrains them again afterwards."""
    cfg = GraphConfig()
    truth = make_truth(5.0, cfg, seed=51)
    keep = (truth.imu.t_us < 2_000_000) | (truth.imu.t_us > 3_000_000)
    imu = ImuSamples(truth.imu.t_us[keep], truth.imu.acc_b[keep], truth.imu.omega_b[keep])
    init = perturbed_init(truth, cfg, seed=52)
    res = run_smoother(truth.t_us, truth.rel, imu, [], init, cfg, GRAVITY_MPS2)
    err = pose_errors(res.T_w_b, truth.T_w_b)
    assert np.all(nees(err, res.cov_rot_trans) < 22.46)
    assert np.max(np.linalg.norm(res.vel_w - truth.vel_w, axis=1)) < 0.5


def test_robust_kernel_in_the_smoother_rejects_a_corrupted_relative_pose():
    cfg = GraphConfig(solver=SolverKind.BATCH, robust_kernel="cauchy", robust_k=2.0)
    truth = make_truth(5.0, cfg, seed=61)
    rel = list(truth.rel)
    bad = rel[8].T_i_j.copy()
    bad[:3, 3] += [3.0, -2.0, 0.5]  # a 3.6 m outlier (sigma ~0.05 m)
    rel[8] = RelativePoseMeasurement(rel[8].t0_us, rel[8].t1_us, bad, rel[8].cov_rot_trans, i=8, j=9)
    init = perturbed_init(truth, cfg, seed=62)
    plain = BatchSmoother(dataclasses.replace(cfg, robust_kernel="none"), GRAVITY_MPS2).solve(
        truth.t_us, rel, truth.imu, [], init)
    robust = BatchSmoother(cfg, GRAVITY_MPS2).solve(truth.t_us, rel, truth.imu, [], init)
    err_plain = np.linalg.norm(plain.T_w_b[-1, :3, 3] - truth.T_w_b[-1, :3, 3])
    err_robust = np.linalg.norm(robust.T_w_b[-1, :3, 3] - truth.T_w_b[-1, :3, 3])
    assert err_robust < 0.3 < err_plain, (err_robust, err_plain)


def test_learned_covariance_scale_and_floor():
    from graphs.factors import learned_covariance

    cfg = GraphConfig(learned_cov_scale=4.0, learned_sigma_floor_rot_rad=0.01, learned_sigma_floor_trans_m=0.1)
    out = learned_covariance(np.eye(6) * 1e-4, cfg)
    np.testing.assert_allclose(np.diag(out), np.r_[np.full(3, 4e-4 + 1e-4), np.full(3, 4e-4 + 1e-2)])


def test_gnss_beyond_max_offset_is_skipped_and_logged(caplog):
    # gate off: the fix is 48 m from the state, which the innovation gate would reject first
    cfg = GraphConfig(gnss_max_offset_s=0.05, gnss_attach="nearest_state", gnss_gate_chi2=0.0)
    sm = IncrementalSmoother(cfg, 0.0, InitialState.make(0, np.eye(4)), use_imu=False)
    far = GnssFix(125_000, np.array([50.0, 0.0, 0.0]), np.full(3, 0.1))  # 125 ms from both states
    with caplog.at_level("DEBUG", logger="graphs.gnss_attach"):
        est = sm.add_state(250_000, _rel(0, 250_000), gnss_fixes=[far])
    assert "0.125 s from the nearest state (max 0.050 s): skipped" in caplog.text
    np.testing.assert_allclose(est.T_w_b[:3, 3], [2.0, 0.0, 0.0], atol=1e-9)


def test_relative_pose_skipping_a_state_is_used_batch():
    """States 0, 1, 2 with measurements 0->1 and 0->2 only: state 2 is placed by the skip."""
    t_us = np.array([0, 250_000, 500_000])
    rel = [_rel(0, 250_000), RelativePoseMeasurement(0, 500_000, make_pose(np.eye(3), [4.5, 0, 0]),
                                                     np.eye(6) * 1e-4)]
    res = BatchSmoother(CFG, 0.0).solve(t_us, rel, None, [], InitialState.make(0, np.eye(4)))
    np.testing.assert_allclose(res.T_w_b[:, 0, 3], [0.0, 2.0, 4.5], atol=1e-6)
    # no ISAM2 pass to start from (it needs consecutive relative poses): the composed start
    for init in ("incremental", "composed"):
        cfg = dataclasses.replace(CFG, batch_init=init)
        res = BatchSmoother(cfg, 0.0).solve(t_us, rel, None, [], InitialState.make(0, np.eye(4)))
        np.testing.assert_allclose(res.T_w_b[:, 0, 3], [0.0, 2.0, 4.5], atol=1e-6)


def test_incremental_route_rejects_a_skipping_relative_pose():
    rel = [_rel(0, 250_000), RelativePoseMeasurement(0, 500_000, np.eye(4), np.eye(6) * 1e-4)]
    with pytest.raises(ValueError, match="relative poses must join consecutive states"):
        run_smoother(np.array([0, 250_000, 500_000]), rel, None, [], InitialState.make(0, np.eye(4)),
                     CFG, 0.0)


def test_unknown_start_tilt_is_estimated_from_gravity():
    """A start pose 2 degrees off in pitch (an identity start on a slope): held at the start
    pose's tilt, gravity leaks 0.34 m/s^2 into the horizontal and the drive bends; with the
    default tilt prior the IMU recovers the tilt and the drive is as good as from a surveyed
    start."""
    cfg = GraphConfig()
    truth = make_truth(20.0, cfg, seed=41)
    good = perturbed_init(truth, dataclasses.replace(cfg, prior_tilt_sigma_rad=None), seed=42)
    tilt = np.eye(4)
    tilt[:3, :3] = gtsam.Rot3.Ry(np.radians(2.0)).matrix()
    init = dataclasses.replace(good, T_w_b=good.T_w_b @ tilt)
    errors = {}
    for name, sigma, start in (("surveyed", None, good), ("held", None, init),
                               ("estimated", cfg.prior_tilt_sigma_rad, init)):
        res = run_smoother(truth.t_us, truth.rel, truth.imu, [], start,
                           dataclasses.replace(cfg, prior_tilt_sigma_rad=sigma), GRAVITY_MPS2)
        # the position error after removing the (gauge) start offset
        drift = (res.T_w_b[:, :3, 3] - res.T_w_b[0, :3, 3]) - (truth.T_w_b[:, :3, 3] - truth.T_w_b[0, :3, 3])
        errors[name] = float(np.max(np.linalg.norm(drift, axis=1)))
        if name == "estimated":
            # the first state's tilt comes back to the truth's
            assert np.max(np.abs(pose_errors(res.T_w_b[:1], truth.T_w_b[:1])[0, :2])) < np.radians(0.3)
    # (the synthetic odometry drifts 3.6 m over the 20 s even from the surveyed start)
    assert errors["estimated"] - errors["surveyed"] < 0.25, errors
    assert errors["held"] - errors["surveyed"] > 0.75, errors


def test_measured_axes_decouple_what_the_front_end_did_not_see():
    from graphs.factors import UNMEASURED_SIGMA_ROT_RAD, learned_covariance

    cfg = GraphConfig(between_sigma_z_m=0.3, between_sigma_tilt_rad=0.05)
    rng = np.random.default_rng(0)
    A = rng.normal(0, 0.01, (6, 6))
    cov = A @ A.T + 1e-4 * np.eye(6)
    np.testing.assert_allclose(learned_covariance(cov, cfg), cov)  # a 3-D front end: as it is
    planar = learned_covariance(cov, cfg, planar=True)
    kept = [2, 3, 4]  # yaw, x, y: the joint block the radar measured is unchanged
    np.testing.assert_allclose(planar[np.ix_(kept, kept)], cov[np.ix_(kept, kept)])
    np.testing.assert_allclose(np.diag(planar)[[0, 1, 5]], [0.05**2, 0.05**2, 0.3**2])
    for a in (0, 1, 5):
        assert np.count_nonzero(planar[a]) == 1 and np.count_nonzero(planar[:, a]) == 1
    trans_only = learned_covariance(cov, cfg, rotation_measured=False, planar=True)
    np.testing.assert_allclose(np.diag(trans_only)[:3], UNMEASURED_SIGMA_ROT_RAD**2)
    np.testing.assert_allclose(trans_only[3:5, 3:5], cov[3:5, 3:5])
    # without the IMU nothing else could decide those axes: the front end's covariance stays
    np.testing.assert_allclose(learned_covariance(cov, cfg, use_imu=False, rotation_measured=False,
                                                  planar=True), cov)

