"""The radar encoder is chosen by ``model.radar_encoder`` and read only through its interface
(``network/radar_encoder.py``): the registry builds the named one, an unknown name is refused in
one line, and RaCI-Net runs with any encoder that keeps the interface (one without matches
included) while a checkpoint from before the setting loads as Under the Radar."""
from __future__ import annotations

import importlib

import pytest
import torch
from torch import nn

import network.raci_net as raci_net
from network.config import ModelConfig, RadarEncoderName
from network.radar_encoder import RadarEncoder, RadarFrames
from network.radar_encoders import REGISTRY, make_radar_encoder
from network.radar_encoders.under_the_radar import UnderTheRadar


class PooledRadar(RadarEncoder):
    """The smallest encoder the interface allows: a linear map of the pooled scan difference,
    no pose, no matches, no per-scan cache."""

    name = "pooled"

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.feature_dim = 5
        self.fc = nn.Linear(16, self.feature_dim)

    def forward(self, radar, first=None):
        pooled = nn.functional.adaptive_avg_pool2d(radar.flatten(0, 1), 4).reshape(*radar.shape[:2], 16)
        return RadarFrames(feature=self.fc(pooled[:, 1:] - pooled[:, :-1]))


def test_every_registered_name_builds_its_encoder(tiny_cfg):
    assert [m.value for m in RadarEncoderName] == list(REGISTRY)
    for name, module in REGISTRY.items():
        enc = make_radar_encoder(tiny_cfg(radar_encoder=name))
        assert isinstance(enc, RadarEncoder) and enc.name == name
        assert importlib.import_module(module).make is not None
    assert isinstance(make_radar_encoder(tiny_cfg()), UnderTheRadar)  # the default


def test_an_unknown_encoder_is_refused_in_one_line(tiny_cfg):
    with pytest.raises(ValueError) as err:
        tiny_cfg(radar_encoder="lidar_net")
    msg = str(err.value)
    assert msg == "model.radar_encoder: 'lidar_net' is not one of ['under_the_radar']"
    assert "\n" not in msg


def test_the_config_loader_refuses_an_unknown_encoder():
    from hybrid.config import load_config
    from hybrid.errors import ConfigError

    with pytest.raises(ConfigError, match=r"^model\.radar_encoder: 'x' is not one of \['under_the_radar'\]$"):
        load_config(None, ("model.radar_encoder=x",))


def test_raci_net_runs_any_encoder_of_the_interface(tiny_cfg, make_inputs, monkeypatch):
    monkeypatch.setattr(raci_net, "make_radar_encoder", PooledRadar)
    cfg = tiny_cfg()
    net = raci_net.RaciNet(cfg)
    assert net.missing_radar.shape == (5,)
    inputs = make_inputs(cfg, batch=2, frames=3)
    out = net(**inputs)
    assert out.pose.shape == (2, 3, 6) and torch.isfinite(out.cov).all()
    assert out.radar_pose_aux is None and out.radar_keypoints_m is None and out.radar_pseudo_m is None
    # streaming: the cache carries the (absent) last scan; the step matches the window's frame
    net.eval()
    with torch.no_grad():
        whole = net(**inputs)
        step = net.step(inputs["radar"][:, 2:4], inputs["camera"][:, 2:4], inputs["imu"][:, 2],
                        inputs["camera_valid"][:, 2:4], inputs["radar_valid"][:, 2:4],
                        state=net(**{k: v[:, :3] if k != "imu" else v[:, :2] for k, v in inputs.items()}).state)
    torch.testing.assert_close(step.pose[:, 0], whole.pose[:, 2])


def test_the_match_prior_needs_an_encoder_that_gives_matches(tiny_cfg, monkeypatch):
    monkeypatch.setattr(raci_net, "make_radar_encoder", PooledRadar)
    with pytest.raises(ValueError, match="pose_prior=imu_radar needs a radar encoder that gives matches"):
        raci_net.RaciNet(tiny_cfg(pose_prior="imu_radar"))


def test_radar_frames_travel_as_plain_tensors(tiny_cfg, make_inputs):
    """What the heads stage caches: pose and matches as named tensors, and back."""
    cfg = tiny_cfg()
    frames = UnderTheRadar(cfg)(make_inputs(cfg, batch=1, frames=2)["radar"])
    plain = frames.tensors()
    assert {"pose_aux", "keypoints_m", "pseudo_m", "match_weights", "lse", "in_range"} <= set(plain)
    back = RadarFrames.from_tensors(frames.feature, plain)
    assert torch.equal(back.pose, frames.pose) and back.last_scan is None
    assert torch.equal(back.matches.keypoints_m, frames.matches.keypoints_m)
    assert torch.equal(back.matches.evidence.spread_m, frames.matches.evidence.spread_m)
    assert RadarFrames.from_tensors(frames.feature, {}).matches is None


def test_a_checkpoint_without_the_setting_is_under_the_radar():
    """The shipped checkpoint's stored config has no ``radar_encoder``: it loads as the default,
    with the same weights' names (``radar_encoder.unet...``)."""
    from hybrid.checkpoint import load_checkpoint, load_model
    from hybrid.pipeline.run_sequence import DEFAULT_CHECKPOINT

    stored = torch.load(DEFAULT_CHECKPOINT, map_location="cpu", weights_only=True)["config"]["model"]
    assert "radar_encoder" not in stored
    model, cfg, _ = load_model(DEFAULT_CHECKPOINT)
    assert cfg.model.radar_encoder is RadarEncoderName.under_the_radar
    assert isinstance(model.radar_encoder, UnderTheRadar)
    assert any(k.startswith("radar_encoder.unet.") for k in load_checkpoint(DEFAULT_CHECKPOINT).model_state)
