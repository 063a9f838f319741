"""graphs/gnss_gate.py: the chi-square innovation gate, alone and inside both smoothers."""
from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest
from graph_truth import gnss_fixes, make_truth

from graphs.config import BatchInit, GraphConfig, SolverKind
from graphs.gnss_gate import GnssGate, antenna_prediction, innovation_d2
from graphs.initial_state import InitialState
from graphs.smoother import run_smoother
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


def test_scattered_outliers_are_never_accepted_however_many():
    """Rejections alone never re-acquire: 40 outliers in scattered directions all stay out."""
    gate = GnssGate(threshold=21.1, max_consecutive=2)
    rng = np.random.default_rng(0)
    dirs = rng.normal(0.0, 1.0, (40, 3))
    far = [GnssFix(t, 100.0 * d / np.linalg.norm(d), np.ones(3)) for t, d in enumerate(dirs)]
    verdicts = [gate.test(f, np.zeros(3), np.eye(3)) for f in far]
    assert not any(verdicts)
    assert gate.n_rejected == 40 and gate.reacquired == 0 and gate.checked == 40
    assert "40 of 40 fixes rejected" in gate.summary()
    assert GnssGate(0.0, 2).test(far[0], np.zeros(3), np.zeros((3, 3)))  # disabled


def test_agreeing_fixes_reacquire_a_drifted_estimate():
    """Three rejected fixes in a row with the same innovation (within their noise) and an offset
    within 10 predicted sigmas: the estimate has drifted and the third re-acquires it; a good fix
    in between, or a fix that disagrees, restarts the count."""
    gate = GnssGate(threshold=21.1, max_consecutive=3)
    P = np.eye(3)  # the prediction's 1 m sigma; an 8 m offset is d2 = 32 (rejected), 0.6 inflated
    off = np.array([8.0, 0.0, 0.0])
    fixes = [off, off + 0.5, off, np.zeros(3), off, off - 0.5, -off, off, off + 0.3, off]
    verdicts = [gate.test(GnssFix(t, p, np.ones(3)), np.zeros(3), P) for t, p in enumerate(fixes)]
    assert verdicts == [False, False, True, True, False, False, False, False, False, True]
    assert gate.reacquired == 2 and gate.n_rejected == 7


def test_a_constant_offset_burst_far_beyond_the_drift_bound_stays_out():
    """30 fixes 50 m off in the same direction agree with each other, but no front end drifts
    50 m against a 0.3 m sigma: they stay rejected, and a good fix after them is accepted."""
    gate = GnssGate(threshold=21.1, max_consecutive=3)
    P = 0.09 * np.eye(3)
    burst = [gate.test(GnssFix(t, np.array([50.0, 0.0, 0.0]), np.full(3, 1.5)), np.zeros(3), P)
             for t in range(30)]
    assert not any(burst) and gate.reacquired == 0
    assert gate.test(GnssFix(30, np.array([0.5, -0.3, 0.0]), np.full(3, 1.5)), np.zeros(3), P)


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


def _faulty(fixes: list[GnssFix], kind: str, rng: np.random.Generator) -> list[GnssFix]:
    """GNSS faults of a city drive: a burst of N fixes 20-100 m off (each its own direction,
    ``burstN``, or all the same, ``sameN``), a 30 m ramp over 60 s, one fix 1 km off."""
    out = list(fixes)

    def move(n: int, d: np.ndarray) -> None:
        out[n] = GnssFix(out[n].t_us, out[n].pos_enu + d, out[n].sigma_m)

    start = 20
    if kind.startswith(("burst", "same")):
        n_bad = int(kind[5:] if kind.startswith("burst") else kind[4:])
        common = rng.normal(0.0, 1.0, 3) * np.array([1.0, 1.0, 0.2])
        for n in range(start, start + n_bad):
            d = common if kind.startswith("same") else rng.normal(0.0, 1.0, 3) * np.array([1.0, 1.0, 0.2])
            move(n, d / np.linalg.norm(d) * rng.uniform(20.0, 100.0))
    elif kind == "ramp":
        for k, n in enumerate(range(start, start + 60)):
            move(n, np.array([30.0, 0.0, 0.0]) * (k + 1) / 60)
    elif kind == "jump":
        move(start, np.array([1000.0, 0.0, 0.0]))
    return out


@pytest.fixture(scope="module")
def long_drive():
    cfg = GraphConfig(solver=SolverKind.BATCH)
    truth = make_truth(110.0, cfg, seed=21, rel_cov_scale=4.0)
    fixes = gnss_fixes(truth, 1.0, 1.5, seed=22, offset_s=0.1)
    init = InitialState.make(0, truth.T_w_b[0], truth.vel_w[0])
    clean = run_smoother(truth.t_us, truth.rel, truth.imu, fixes, init, cfg, GRAVITY_MPS2)
    return cfg, truth, fixes, init, clean


RAMP_LIMIT = ("a receiver walking 0.5 m/s away from the truth stays inside the gate while the "
              "estimate follows it (12.7 m against 0.50 m clean); telling it from drift needs the "
              "odometry's own relative motion over tens of seconds, which the gate does not test")


@pytest.mark.parametrize("kind", ["burst3", "burst6", "burst10", "burst20", "burst30", "same10",
                                  "same30", "jump",
                                  pytest.param("ramp", marks=pytest.mark.xfail(strict=True, reason=RAMP_LIMIT))])
def test_gnss_faults_leave_the_error_within_1p5x_of_the_clean_run(long_drive, kind):
    cfg, truth, fixes, init, clean = long_drive
    bad = _faulty(fixes, kind, np.random.default_rng(len(kind)))
    res = run_smoother(truth.t_us, truth.rel, truth.imu, bad, init, cfg, GRAVITY_MPS2)
    assert _rmse(res, truth) <= 1.5 * _rmse(clean, truth), (kind, _rmse(res, truth), _rmse(clean, truth))
    # no good fix is rejected because of the fault: at most the moved ones are
    n_moved = sum(not np.array_equal(f.pos_enu, g.pos_enu) for f, g in zip(bad, fixes))
    assert res.gnss_rejected <= n_moved + clean.gnss_rejected, (kind, res.gnss_rejected, n_moved)
