"""Tiny configs and data shared by the training, pipeline and CLI tests.

Everything here is real (simulator, reader, network, GTSAM) — only small: a 64 px radar image
at 1 m/px, a 32x40 camera, 8 IMU samples per frame, a few-thousand-parameter RaCI-Net.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import yaml

from hybrid.config import Config, config_from_dict
from hybrid.configio import merge

REPO = Path(__file__).resolve().parents[1]
TINY_RECIPE = REPO / "configs" / "sim" / "tiny.yaml"

TINY_MODEL = dict(
    radar_px=64, radar_res_m=1.0, radar_patch_px=16, radar_unet_channels=[4, 8],
    radar_match_stride=2, radar_match_chunk=0, radar_desc_proj_channels=2, radar_feature_dim=8,
    camera_height=32, camera_width=40, camera_encoder_channels=[4, 8, 8], camera_fmap_dim=8,
    camera_hidden_dim=8, camera_context_dim=4, camera_motion_dim=8, camera_corr_levels=2,
    camera_corr_radius=1, camera_iters=2, camera_pool_hw=[2, 2], camera_feature_dim=8,
    imu_samples=8, imu_hidden_dim=8, attention_hidden_dim=8, temporal_hidden_dim=16,
    pose_head_hidden_dim=16, covariance_head_hidden_dim=8,
)
TINY_DATA = dict(radar_cart_px=64, radar_cart_res_m=1.0, camera_height=32, camera_width=40,
                 imu_samples=8, window=2)
TINY_TRAIN = dict(epochs=1, batch_size=2, max_windows_per_epoch=4, nll_warmup_epochs=1,
                  val_chunk=8, threads=1)


def tiny_config(**sections) -> Config:
    """A tiny Config; ``sections`` are nested dict overrides, e.g. ``train={"epochs": 2}``."""
    raw = {"data": TINY_DATA, "model": TINY_MODEL, "train": TINY_TRAIN}
    return config_from_dict(merge(raw, sections))


def write_tiny_config(path: Path, **sections) -> Path:
    """The same tiny config as a YAML file (for the CLI)."""
    from hybrid.config import config_to_dict

    path.write_text(yaml.safe_dump(config_to_dict(tiny_config(**sections))))
    return path


def simulate_tiny_dataset(out: Path) -> Path:
    """configs/sim/tiny.yaml: train (2 x 40 m), val (1 x 40 m), test (1 x 40 m with faults)."""
    from hybrid.sim.recipe import simulate_recipe

    simulate_recipe(TINY_RECIPE, out, workers=1)
    return out


def tiny_sim_config():
    from hybrid.sim.recipe import load_recipe

    return dataclasses.replace(load_recipe(TINY_RECIPE).sim, workers=1)
