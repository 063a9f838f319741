"""Tiny RaCI-Net configs and seeded inputs for fast CPU tests."""
from __future__ import annotations

import dataclasses
from typing import Callable

import pytest
import torch

from network.config import ModelConfig

TINY = dict(
    radar_px=32, radar_res_m=0.5, radar_patch_px=8, radar_unet_channels=(4, 8), radar_match_stride=1,
    radar_match_chunk=0, radar_desc_proj_channels=2, radar_feature_dim=8,
    camera_height=32, camera_width=40, camera_encoder_channels=(4, 8, 8), camera_fmap_dim=8,
    camera_hidden_dim=8, camera_context_dim=4, camera_motion_dim=8, camera_corr_levels=2,
    camera_corr_radius=1, camera_iters=2, camera_pool_hw=(2, 2), camera_feature_dim=8,
    imu_samples=8, imu_hidden_dim=8, attention_hidden_dim=8, temporal_hidden_dim=16,
    pose_head_hidden_dim=16, covariance_head_hidden_dim=8,
)


@pytest.fixture(autouse=True)
def _single_thread() -> None:
    torch.set_num_threads(1)
    torch.manual_seed(0)


@pytest.fixture
def tiny_cfg() -> Callable[..., ModelConfig]:
    """``tiny_cfg(**overrides)`` -> a very small ModelConfig."""

    def make(**overrides) -> ModelConfig:
        return dataclasses.replace(ModelConfig(**TINY), **overrides)

    return make


@pytest.fixture
def make_inputs() -> Callable[..., dict[str, torch.Tensor]]:
    """``make_inputs(cfg, batch, frames, seed)`` -> radar, camera, imu, camera_valid, radar_valid."""

    def make(cfg: ModelConfig, batch: int = 2, frames: int = 2, seed: int = 0) -> dict[str, torch.Tensor]:
        g = torch.Generator().manual_seed(seed)
        return {
            "radar": torch.rand(batch, frames + 1, 1, cfg.radar_px, cfg.radar_px, generator=g),
            "camera": torch.rand(batch, frames + 1, 3, cfg.camera_height, cfg.camera_width, generator=g),
            "imu": torch.randn(batch, frames, cfg.imu_samples, 6, generator=g),
            "camera_valid": torch.ones(batch, frames + 1, dtype=torch.bool),
            "radar_valid": torch.ones(batch, frames + 1, dtype=torch.bool),
        }

    return make
