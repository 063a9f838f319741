"""Warnings once per cause: an IMU dropout over several intervals is one warning with a count."""
from __future__ import annotations

import logging

import pytest
from graph_truth import make_truth, perturbed_init

from graphs.config import GraphConfig, SolverKind
from graphs.smoother import run_smoother
from graphs.types import ImuSamples
from hybrid.constants import GRAVITY_MPS2


@pytest.mark.parametrize("solver", [SolverKind.BATCH, SolverKind.INCREMENTAL])
def test_imu_dropout_is_one_warning_with_its_count(solver, caplog):
    cfg = GraphConfig(solver=solver)
    truth = make_truth(5.0, cfg, seed=51)
    keep = (truth.imu.t_us < 2_000_000) | (truth.imu.t_us > 3_000_000)
    imu = ImuSamples(truth.imu.t_us[keep], truth.imu.acc_b[keep], truth.imu.omega_b[keep])
    with caplog.at_level(logging.WARNING, logger="graphs"):
        run_smoother(truth.t_us, truth.rel, imu, [], perturbed_init(truth, cfg, seed=52), cfg, GRAVITY_MPS2)
    msgs = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(msgs) == 1, msgs
    assert "4 of 20 state intervals (1 gap(s), first [2000000, 2250000] us)" in msgs[0]
