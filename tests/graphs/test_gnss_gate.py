"""graphs/gnss_gate.py: the chi-square innovation gate, alone and inside both smoothers."""
from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest
from graph_truth import gnss_fixes, make_truth

from graphs.config import BatchInit, GraphConfig, SolverKind
from graphs.gnss_gate import GnssGate, antenna_prediction, innovation_d2
from graphs.smoother import InitialState, run_smoother
from graphs.types import GnssFix
from hybrid.constants import GRAVITY_MPS2
from hybrid.geometry import make_pose, rot_z


def test_innovation_d2_known_answers():
    z = np.array([3.0, 0.0, 0.0])
    assert innovation_d2(np.zeros(3), np.zeros((3, 3)), z, np.ones(3)) == pytest.approx(9.0)
    # prediction as uncertain as the fix: S = 2 I
    assert innovation_d2(np.zeros(3), np.eye(3), z, np.ones(3)) == pytest.approx(4.5)
    assert innovation_d2(np.zeros(3), np.full((3, 3), np.nan), z, np.ones(3)) == np.inf


def test_antenna_prediction_rotates_the_lever_arm_and_its_covariance():
    T = make_pose(rot_z(np.pi / 2), np.array([10.0, 0.0, 0.0]))
    cov = np.zeros((6, 6))
    cov[2, 2] = 0.01  # yaw variance [rad^2]
    pos, P = antenna_prediction(T, cov, np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(pos, [10.0, 1.0, 0.0], atol=1e-12)
    # a yaw error moves a 1 m forward arm sideways (world -x here) by 1 m per rad
    np.testing.assert_allclose(P, np.diag([0.01, 0.0, 0.0]), atol=1e-12)


def test_gate_counts_and_reacquires_after_a_run_of_rejections():
    """Outliers in scattered directions are rejected until max_consecutive is reached."""
    gate = GnssGate(threshold=21.1, max_consecutive=2)
    dirs = [np.array([100.0, 0.0, 0.0]), np.array([0.0, 100.0, 0.0]), np.array([-100.0, 0.0, 0.0]),
            np.array([0.0, -100.0, 0.0])]
    far = [GnssFix(t, d, np.ones(3)) for t, d in enumerate(dirs)]
    verdicts = [gate.test(f, np.zeros(3), np.zeros((3, 3))) for f in far]
    assert verdicts == [False, False, True, False]
    assert gate.n_rejected == 3 and gate.reacquired == 1 and gate.checked == 4
    assert "3 of 4 fixes rejected" in gate.summary()
    assert GnssGate(0.0, 2).test(far[0], np.zeros(3), np.zeros((3, 3)))  # disabled


def test_the_same_offset_twice_is_drift_and_is_accepted():
    """Two rejected fixes in a row with the same innovation (within their noise): the estimate
    has drifted, so the second re-acquires it; a good fix in between resets the rule."""
    gate = GnssGate(threshold=21.1, max_consecutive=10)
    off = np.array([30.0, -20.0, 0.0])
    fixes = [GnssFix(0, off, np.ones(3)), GnssFix(1, off + 1.0, np.ones(3)),
             GnssFix(2, off, np.ones(3)), GnssFix(3, np.zeros(3), np.ones(3)), GnssFix(4, off, np.ones(3))]
    verdicts = [gate.test(f, np.zeros(3), np.zeros((3, 3))) for f in fixes]
    assert verdicts == [False, True, False, True, False]
    assert gate.reacquired == 1 and gate.n_rejected == 3


def _outlier_case(seed: int = 3):
    cfg = GraphConfig(solver=SolverKind.BATCH)
    truth = make_truth(40.0, cfg, seed=seed, rel_cov_scale=4.0)
    fixes = gnss_fixes(truth, 1.0, 1.5, seed=seed + 1, offset_s=0.1)
    bad = fixes.copy()
    for n in (8, 15, 22, 30):  # four fixes moved 50 m
        f = bad[n]
        bad[n] = GnssFix(f.t_us, f.pos_enu + np.array([50.0, -10.0, 0.0]) * 50.0 / np.hypot(50, 10),
                         f.sigma_m)
    return cfg, truth, fixes, bad


def _rmse(res, truth) -> float:
    return float(np.sqrt(np.mean(np.sum((res.T_w_b[:, :3, 3] - truth.T_w_b[:, :3, 3]) ** 2, axis=1))))


@pytest.mark.parametrize("route", ["batch", "batch_composed", "incremental"])
def test_four_50m_outliers_are_rejected_and_do_not_raise_the_error(route, caplog):
    cfg, truth, clean, bad = _outlier_case()
    cfg = {"batch": cfg, "batch_composed": dataclasses.replace(cfg, batch_init=BatchInit.COMPOSED),
           "incremental": dataclasses.replace(cfg, solver=SolverKind.INCREMENTAL)}[route]
    init = InitialState.make(0, truth.T_w_b[0], truth.vel_w[0])
    ref = run_smoother(truth.t_us, truth.rel, truth.imu, clean, init, cfg, GRAVITY_MPS2)
    with caplog.at_level(logging.WARNING, logger="graphs.gnss_gate"):
        res = run_smoother(truth.t_us, truth.rel, truth.imu, bad, init, cfg, GRAVITY_MPS2)
    ungated = run_smoother(truth.t_us, truth.rel, truth.imu, bad, init,
                           dataclasses.replace(cfg, gnss_gate_chi2=0.0), GRAVITY_MPS2)
    assert ref.gnss_rejected == 0
    assert res.gnss_rejected == 4
    assert _rmse(res, truth) <= _rmse(ref, truth) * 1.1 + 0.02, (_rmse(res, truth), _rmse(ref, truth))
    assert _rmse(ungated, truth) > 2.0 * _rmse(ref, truth)  # the outliers do matter ungated
    lines = [r for r in caplog.records if "innovation gate" in r.getMessage()]
    assert len(lines) == 1 and "4 of" in lines[0].getMessage()
