"""The shipped checkpoint (hybrid/assets/raci_default.pt) loads with this code and is the model
its MODEL.md describes: radar + IMU RaCI-Net refining the imu_radar pose prior (the gyro's
rotation kept, the translation of the radar scans' correlation refined)."""
from __future__ import annotations

import torch

from hybrid.checkpoint import load_model
from hybrid.pipeline.run_sequence import DEFAULT_CHECKPOINT
from network.config import FusionMode, PosePrior, RadarPriorTranslation


def test_shipped_checkpoint_loads_and_is_the_prior_model():
    model, cfg, ckpt = load_model(DEFAULT_CHECKPOINT)
    assert cfg.model.fusion is FusionMode.TWO_STAGE
    assert cfg.model.pose_prior is PosePrior.IMU_RADAR and cfg.model.radar_max_range_m == 68.0
    assert cfg.model.use_radar and cfg.model.use_imu and not cfg.model.use_camera
    assert cfg.model.radar_prior_translation is RadarPriorTranslation.CORRELATION
    assert not cfg.model.pose_prior_refine_rotation
    assert sum(p.numel() for p in model.parameters()) > 500_000
    assert ckpt.optimizer_state is None  # a file to ship, not to resume
    # the calibration's rotation of the simulated vehicle (radar z down, body z up)
    R = model.R_pose_body
    torch.testing.assert_close(R @ R.T, torch.eye(3), atol=1e-6, rtol=0)
    assert R[2, 2] < -0.99
    # --set overrides the stored graph settings
    _, plain, _ = load_model(DEFAULT_CHECKPOINT, overrides=("graph.learned_cov_scale=2",))
    assert plain.graph.learned_cov_scale == 2.0
    assert not any(torch.isnan(p).any() for p in model.parameters())


def test_shipped_checkpoint_carries_its_validation_calibration():
    """The covariance calibration and the correlated-error graph of docs/RESULTS.md ("Fusion"),
    fitted on the validation split: lateral sigma x2.9, forward x1.08, the error states."""
    _, cfg, _ = load_model(DEFAULT_CHECKPOINT)
    scale = cfg.model.covariance_sigma_scale
    assert 1.0 < scale[0] < 1.2 and 2.5 < scale[1] < 3.2 and scale[3:] == (1.0, 1.0, 1.0)
    assert cfg.model.rotation_from_gyro  # so the graph takes its translation only
    assert cfg.graph.learned_error_correlation == 0.6 and cfg.graph.learned_error_time_constant_s == 2.0
    assert cfg.graph.batch_init_lag_s == 10.0
