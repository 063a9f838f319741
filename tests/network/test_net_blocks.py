"""Fusion, temporal LSTM, heads, IMU and camera encoders in isolation."""
from __future__ import annotations

import pytest
import torch

from network.camera_encoder import CameraEncoder
from network.config import CovarianceMode
from network.correlation import CorrPyramid
from network.fusion import ConcatFusion, SoftFusion, TwoStageAttentionFusion
from network.heads import CovarianceHead, PoseHead
from network.imu_encoder import ImuEncoder
from network.temporal import TemporalLSTM

DIMS = {"imu": 3, "radar": 4, "camera": 5}


def _features(batch: int = 2, frames: int = 3, seed: int = 0) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    feats = {m: torch.randn(batch, frames, d, generator=g) for m, d in DIMS.items()}
    return feats, torch.ones(batch, frames, 2)


def test_two_stage_follows_the_equations():
    fusion = TwoStageAttentionFusion(DIMS, hidden_dim=6)
    feats, flags = _features()
    fused, masks = fusion(feats, flags)
    z_self = {m: masks[f"self_{m}"] * feats[m] for m in DIMS}
    expected = []
    for m in ("imu", "radar", "camera"):
        others = torch.cat([z_self[n] for n in ("imu", "radar", "camera") if n != m] + [flags], -1)
        torch.testing.assert_close(masks[f"cross_{m}"], fusion.cross_attention[m](others))
        torch.testing.assert_close(masks[f"self_{m}"], fusion.self_attention[m](feats[m]))
        expected.append(masks[f"cross_{m}"] * z_self[m])
    torch.testing.assert_close(fused, torch.cat(expected, -1))
    # the cross mask of a modality does not depend on that modality's own feature
    feats2 = dict(feats, camera=feats["camera"] + 1.0)
    _, masks2 = fusion(feats2, flags)
    torch.testing.assert_close(masks2["cross_camera"], masks["cross_camera"])
    assert not torch.allclose(masks2["cross_imu"], masks["cross_imu"])


def test_soft_and_concat_fusion():
    feats, flags = _features()
    concat = torch.cat([feats["imu"], feats["radar"], feats["camera"]], -1)
    fused, masks = SoftFusion(DIMS, 6)(feats, flags)
    torch.testing.assert_close(fused, masks["soft"] * concat)
    fused, masks = ConcatFusion(DIMS, 6)(feats, flags)
    assert masks == {} and torch.equal(fused, concat)


def test_fusion_rejects_wrong_feature_width():
    feats, flags = _features()
    feats["radar"] = feats["radar"][..., :3]
    with pytest.raises(ValueError, match=r"radar feature: expected shape \(B, W, D_m\) = \(2, 3, 4\), got \(2, 3, 3\)"):
        TwoStageAttentionFusion(DIMS, 6)(feats, flags)


def test_temporal_window_equals_repeated_steps():
    lstm = TemporalLSTM(5, 7, layers=2)
    x = torch.randn(3, 6, 5, generator=torch.Generator().manual_seed(1))
    window, final = lstm(x)
    state, steps = None, []
    for k in range(6):
        out, state = lstm.step(x[:, k], state)
        steps.append(out)
    torch.testing.assert_close(torch.stack(steps, 1), window)
    torch.testing.assert_close(state[0], final[0])
    # two half windows with carried state = one window
    first, s = lstm(x[:, :3])
    second, _ = lstm(x[:, 3:], s)
    torch.testing.assert_close(torch.cat([first, second], 1), window)


def test_temporal_rejects_a_state_of_another_batch():
    lstm = TemporalLSTM(5, 7, layers=1)
    _, state = lstm(torch.zeros(2, 1, 5))
    with pytest.raises(ValueError, match=r"temporal state h: expected shape \(layers, B, hidden\) = \(1, 3, 7\)"):
        lstm.step(torch.zeros(3, 5), state)


@pytest.mark.parametrize("mode", ["diag", "full"])
def test_covariance_head_is_spd_even_for_large_outputs(mode):
    head = CovarianceHead(4, 8, CovarianceMode(mode), -12.0, 4.0)
    x = 100.0 * torch.randn(5, 2, 4, generator=torch.Generator().manual_seed(2))
    log_var, cov = head(x)
    assert torch.allclose(cov, cov.transpose(-1, -2))
    assert (torch.linalg.eigvalsh(cov.double()) > 0).all()
    torch.linalg.cholesky(cov)  # float32 Cholesky succeeds
    assert log_var.min() >= -12.0 and log_var.max() <= 4.0
    torch.testing.assert_close(torch.diagonal(cov, dim1=-2, dim2=-1), log_var.exp())
    if mode == "diag":
        assert torch.equal(cov, torch.diag_embed(log_var.exp()))
    else:
        assert (cov - torch.diag_embed(torch.diagonal(cov, dim1=-2, dim2=-1))).abs().max() > 0


def test_imu_normalisation_buffers(tiny_cfg):
    cfg = tiny_cfg()
    enc = ImuEncoder(cfg)
    g = torch.Generator().manual_seed(3)
    imu = torch.randn(4, 2, cfg.imu_samples, 6, generator=g) * 3.0 + 9.8
    raw_norm = (imu - imu.reshape(-1, 6).mean(0)) / imu.reshape(-1, 6).std(0, correction=0)
    reference = enc(raw_norm)
    enc.fit_normalisation(imu)
    torch.testing.assert_close(enc(imu), reference, atol=1e-5, rtol=1e-4)
    restored = ImuEncoder(cfg)
    restored.load_state_dict(enc.state_dict())
    torch.testing.assert_close(restored.imu_std, enc.imu_std)


def test_imu_rejects_non_positive_std(tiny_cfg):
    with pytest.raises(ValueError, match=r"expected finite mean and std > 0"):
        ImuEncoder(tiny_cfg()).set_normalisation(torch.zeros(6), torch.tensor([1.0, 1, 1, 0, 1, 1]))


def test_imu_rejects_wrong_sample_count(tiny_cfg):
    cfg = tiny_cfg()
    with pytest.raises(ValueError, match=r"imu: expected shape \(B, W, S, 6\) = \(\*, \*, 8, 6\), got \(1, 1, 48, 6\)"):
        ImuEncoder(cfg)(torch.zeros(1, 1, 48, 6))


def test_correlation_lookup_at_identity_is_the_self_similarity():
    g = torch.Generator().manual_seed(4)
    fmap = torch.randn(1, 8, 6, 7, generator=g)
    corr = CorrPyramid(fmap, fmap, levels=1, radius=0)
    v, u = torch.meshgrid(torch.arange(6.0), torch.arange(7.0), indexing="ij")
    out = corr.lookup(torch.stack([u, v])[None])
    torch.testing.assert_close(out[0, 0], (fmap[0] ** 2).sum(0) / 8 ** 0.5, atol=1e-5, rtol=1e-5)
    assert corr.channels == 1


def test_camera_encoder_shapes_and_static_scene(tiny_cfg):
    cfg = tiny_cfg()
    enc = CameraEncoder(cfg)
    images = torch.rand(2, 3, 3, cfg.camera_height, cfg.camera_width, generator=torch.Generator().manual_seed(5))
    feature, flow = enc(images)
    assert feature.shape == (2, 2, cfg.camera_feature_dim)
    assert flow.shape == (2, 2, 2, cfg.camera_height // 8, cfg.camera_width // 8)
    assert torch.isfinite(flow).all()


def test_pose_head_scales_its_output_to_the_training_targets():
    head = PoseHead(4, 8)
    h = torch.randn(3, 2, 4, generator=torch.Generator().manual_seed(5))
    raw = head(h)  # defaults: mean 0, std 1 -> the plain MLP
    torch.testing.assert_close(raw, head.mlp(h))
    mean = torch.tensor([2.0, 0.1, 0.0, 0.0, 0.0, 0.01])
    std = torch.tensor([0.8, 0.1, 0.05, 0.002, 0.004, 0.03])
    head.set_normalisation(mean, std)
    torch.testing.assert_close(head(h), mean + std * raw)
    with torch.no_grad():  # an untrained head with a zero last layer predicts the mean
        head.mlp[-1].weight.zero_()
        head.mlp[-1].bias.zero_()
    torch.testing.assert_close(head(h), mean.expand(3, 2, 6))
    restored = PoseHead(4, 8)
    restored.load_state_dict(head.state_dict())
    torch.testing.assert_close(restored.pose_std, std)


@pytest.mark.parametrize("mean, std, match", [
    (torch.zeros(5), torch.ones(5), r"expected mean and std of shape \(6,\), got \(5,\)"),
    (torch.zeros(6), torch.tensor([1.0, 1, 1, 0, 1, 1]), "std > 0"),
    (torch.full((6,), float("nan")), torch.ones(6), "finite"),
])
def test_pose_head_rejects_bad_normalisation(mean, std, match):
    with pytest.raises(ValueError, match="pose normalisation: .*" + match):
        PoseHead(4, 8).set_normalisation(mean, std)


@pytest.mark.parametrize("mode", ["diag", "full"])
def test_covariance_head_starts_at_the_target_spread(mode):
    head = CovarianceHead(4, 8, CovarianceMode(mode), -30.0, 4.0)
    with torch.no_grad():
        head.mlp[-1].weight.zero_()
        head.mlp[-1].bias.zero_()
    std = torch.tensor([0.8, 0.1, 0.05, 0.002, 0.004, 0.03])
    head.set_target_std(std)
    log_var, cov = head(torch.randn(2, 3, 4))
    torch.testing.assert_close(log_var, (2 * torch.log(std)).expand(2, 3, 6))
    torch.testing.assert_close(torch.diagonal(cov, dim1=-2, dim2=-1), (std ** 2).expand(2, 3, 6))
