"""ModelConfig validation and the shipped YAML model sections."""
from __future__ import annotations

from pathlib import Path

import pytest

from hybrid.configio import build_dataclass, read_yaml
from hybrid.errors import ConfigError
from network.config import CovarianceMode, FusionMode, ModelConfig
from network.raci_net import RaciNet

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.mark.parametrize("name", ["default.yaml", "paper.yaml"])
def test_shipped_model_sections_build_and_match_their_data_section(name):
    raw = read_yaml(CONFIGS / name)
    cfg = build_dataclass(ModelConfig, raw["model"], "model")
    data = raw.get("data", {})
    for model_key, data_key in (("radar_px", "radar_cart_px"), ("radar_res_m", "radar_cart_res_m"),
                                ("camera_height", "camera_height"), ("camera_width", "camera_width"),
                                ("imu_samples", "imu_samples")):
        if data_key in data:
            assert getattr(cfg, model_key) == data[data_key], (name, model_key)
    assert RaciNet(cfg).encoder_parameters()["total"] > 0


def test_paper_scale_sizes():
    cfg = build_dataclass(ModelConfig, read_yaml(CONFIGS / "paper.yaml")["model"], "model")
    assert cfg.radar_keypoints == 400 and sum(cfg.radar_unet_channels) == 248
    assert cfg.radar_res_m == pytest.approx(0.2384)


def test_strings_become_enums():
    cfg = ModelConfig(fusion="soft", covariance="full")
    assert cfg.fusion is FusionMode.SOFT and cfg.covariance is CovarianceMode.FULL


def test_unknown_fusion_is_a_config_error_naming_the_choices():
    with pytest.raises(ConfigError, match=r"model\.fusion: 'attention' is not one of \['two_stage', 'soft', 'concat'\]"):
        build_dataclass(ModelConfig, {"fusion": "attention"}, "model")


def test_patch_must_divide_the_radar_image():
    with pytest.raises(ValueError, match="radar_px=250 must be a multiple of radar_patch_px=16"):
        ModelConfig(radar_px=250, radar_unet_channels=(8,), radar_match_stride=1)


def test_all_modalities_off():
    with pytest.raises(ValueError, match="at least one of use_radar, use_camera, use_imu must be true"):
        ModelConfig(use_radar=False, use_camera=False, use_imu=False)


def test_camera_size_multiple_of_8():
    with pytest.raises(ValueError, match="camera size 100x320 px must be multiples of 8"):
        ModelConfig(camera_height=100)


def test_too_many_correlation_levels():
    with pytest.raises(ValueError, match="camera_corr_levels=6 leaves a coarsest correlation level of 1 px"):
        ModelConfig(camera_corr_levels=6)


def test_log_var_range_must_be_ordered():
    with pytest.raises(ValueError, match="log_var_min=4.0 must be < log_var_max=-12.0"):
        ModelConfig(log_var_min=4.0, log_var_max=-12.0)


def test_bad_value_through_the_loader_is_a_config_error():
    with pytest.raises(ConfigError, match="radar_res_m must be > 0 m/px, got 0.0"):
        build_dataclass(ModelConfig, {"radar_res_m": 0.0}, "model")


def test_dataclass_defaults_are_the_default_yaml_model_section():
    raw = read_yaml(CONFIGS / "default.yaml")["model"]
    assert build_dataclass(ModelConfig, raw, "model") == ModelConfig()
