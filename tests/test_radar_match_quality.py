"""benchmarks/radar_match_quality.py on the tiny trained checkpoint: finite numbers, clear errors."""
from __future__ import annotations

import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from hybrid.errors import HybridError
from hybrid.checkpoint import save_checkpoint
from network.raci_net import RaciNet
from tiny import tiny_config

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("radar_match_quality", REPO / "benchmarks" / "radar_match_quality.py")
rmq = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rmq)


def test_match_quality_of_a_trained_checkpoint(tiny_dataset, tiny_checkpoint):
    q = rmq.match_quality(tiny_checkpoint, tiny_dataset, "val", 1, 4)
    assert q["frames"] >= 4
    for key in ("median_err_m", "top_median_err_m", "svd_tx_rmse_m", "true_tx_std_m"):
        assert math.isfinite(q[key]) and q[key] >= 0, key
    assert 0.0 <= q["within_1m"] <= 1.0 and 0.0 <= q["top_within_1m"] <= 1.0
    assert 0.0 <= q["inlier_share"] <= 1.0 and 0.0 <= q["svd_inlier_weight_share"] <= 1.0
    assert "prior_t_rmse_m" not in q  # no pose prior in this model


def test_match_quality_of_a_prior_model_reports_the_inlier_fit(tiny_dataset, tmp_path):
    cfg = tiny_config(model={"pose_prior": "imu_radar"})
    path = save_checkpoint(tmp_path / "prior.pt", config=cfg, model_state=RaciNet(cfg.model).state_dict(),
                           epoch=0, loss_weights=torch.ones(6))
    q = rmq.match_quality(path, tiny_dataset, "val", 1, 4)
    assert 0.0 <= q["inlier_weight_share"] <= 1.0
    assert math.isfinite(q["prior_t_rmse_m"]) and q["prior_t_rmse_m"] >= 0
    # the untrained model's yaw is the integrated gyro's: far better than any radar SVD here
    assert q["prior_yaw_rmse_deg"] < 0.1 < q["svd_yaw_rmse_deg"]


def test_match_quality_errors(tiny_dataset, tmp_path):
    cfg = tiny_config(model={"use_radar": False})
    path = save_checkpoint(tmp_path / "noradar.pt", config=cfg, model_state=RaciNet(cfg.model).state_dict(),
                           epoch=0, loss_weights=torch.ones(6))
    with pytest.raises(HybridError, match="noradar.pt: the model has no radar encoder"):
        rmq.match_quality(path, tiny_dataset, "val", 1, 4)
    run = subprocess.run([sys.executable, "benchmarks/radar_match_quality.py", str(path), "--data",
                          str(tiny_dataset)], cwd=REPO, capture_output=True, text=True)
    assert run.returncode == 1
    assert run.stderr.strip().splitlines()[-1].startswith("error: ") and "no radar encoder" in run.stderr
