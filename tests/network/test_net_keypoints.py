"""Spatial-softmax keypoints, the softmax matcher, and the radar encoder's geometry."""
from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from network.keypoints import pixel_grid, sample_at, softmax_match, spatial_softmax_keypoints
from network.kabsch import pixel_to_metres, safe_atan2, weighted_kabsch_2d
from network.radar_encoders.under_the_radar import UnderTheRadar


def test_keypoint_lands_on_a_sharp_detector_peak():
    side, patch = 16, 8
    logits = torch.full((1, 1, side, side), -50.0)
    peaks = [(2, 5), (1, 12), (9, 3), (15, 15)]  # (row, col), one per patch
    for row, col in peaks:
        logits[0, 0, row, col] = 50.0
    scores = torch.zeros(1, 1, side, side)
    scores[0, 0, 9, 3] = 0.7
    uv, score = spatial_softmax_keypoints(logits, scores, patch)
    # patches in row-major order: (0,0), (0,1), (1,0), (1,1)
    expected_uv = torch.tensor([[5.0, 2.0], [12.0, 1.0], [3.0, 9.0], [15.0, 15.0]])
    torch.testing.assert_close(uv[0], expected_uv, atol=1e-4, rtol=0)
    torch.testing.assert_close(score[0], torch.tensor([0.0, 0.0, 0.7, 0.0]), atol=1e-6, rtol=0)


def test_flat_detector_gives_patch_centres():
    uv, _ = spatial_softmax_keypoints(torch.zeros(2, 1, 8, 8), torch.zeros(2, 1, 8, 8), 4)
    torch.testing.assert_close(uv[1], torch.tensor([[1.5, 1.5], [5.5, 1.5], [1.5, 5.5], [5.5, 5.5]]))


def test_pixel_grid_cell_centres_at_stride():
    grid = pixel_grid(2, 2, 4, torch.zeros(1))
    torch.testing.assert_close(grid, torch.tensor([[1.5, 1.5], [5.5, 1.5], [1.5, 5.5], [5.5, 5.5]]))


def _one_hot_maps(side: int, shift_uv: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Descriptor maps whose every pixel is unique; the target is the source shifted by shift_uv."""
    g = torch.Generator().manual_seed(0)
    src = F.normalize(torch.randn(1, 32, side, side, generator=g), dim=1)
    tgt = torch.roll(src, shifts=(shift_uv[1], shift_uv[0]), dims=(2, 3))
    return src, tgt


@pytest.mark.parametrize("chunk", [0, 3])
def test_matcher_finds_a_known_shift(chunk):
    side = 12
    src, tgt = _one_hot_maps(side, (2, -1))
    kp_uv = torch.tensor([[[4.0, 5.0], [6.0, 3.0], [8.0, 8.0], [3.0, 7.0], [5.0, 5.0]]])
    desc_kp = sample_at(src, kp_uv, side)
    pseudo = softmax_match(desc_kp, tgt, stride=1, temperature=0.01, chunk=chunk)
    torch.testing.assert_close(pseudo, kp_uv + torch.tensor([2.0, -1.0]), atol=1e-3, rtol=0)


def test_chunked_matcher_equals_dense_with_gradients():
    side = 8
    src, tgt = _one_hot_maps(side, (1, 1))
    g = torch.Generator().manual_seed(4)
    desc = F.normalize(torch.randn(2, 7, 32, generator=g), dim=-1)
    tgt = tgt.expand(2, -1, -1, -1).clone()
    results = []
    for chunk in (0, 2):
        d = desc.clone().requires_grad_(True)
        t = tgt.clone().requires_grad_(True)
        out = softmax_match(d, t, stride=1, temperature=0.1, chunk=chunk)
        out.square().sum().backward()
        results.append((out.detach(), d.grad, t.grad))
    for a, b in zip(*results):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)


def test_match_then_kabsch_gives_forward_motion_for_content_moving_down():
    """Scene content 2 rows lower in scan k+1 = the radar moved 2 px forward: T_k_k1 has t_x = +2 res."""
    side, res_m = 12, 0.5
    src, tgt = _one_hot_maps(side, (0, 2))
    kp_uv = torch.tensor([[[4.0, 5.0], [6.0, 3.0], [8.0, 8.0], [3.0, 7.0], [5.0, 5.0]]])
    pseudo = softmax_match(sample_at(src, kp_uv, side), tgt, stride=1, temperature=0.01, chunk=0)
    pose = weighted_kabsch_2d(pixel_to_metres(pseudo, side, res_m), pixel_to_metres(kp_uv, side, res_m), torch.ones(1, 5))
    torch.testing.assert_close(pose[0], torch.tensor([2 * res_m, 0.0, 0.0]), atol=1e-3, rtol=0)


def test_radar_encoder_outputs(tiny_cfg):
    cfg = tiny_cfg(radar_match_stride=2, radar_match_chunk=3)
    enc = UnderTheRadar(cfg)
    out = enc(torch.rand(2, 3, 1, cfg.radar_px, cfg.radar_px, generator=torch.Generator().manual_seed(5)))
    n_kp = cfg.radar_keypoints
    assert out.feature.shape == (2, 2, cfg.radar_feature_dim)
    assert out.keypoints_uv.shape == out.pseudo_uv.shape == (2, 2, n_kp, 2)
    assert (out.matches.weights >= 0).all() and (out.matches.weights <= 1).all()
    assert (out.pseudo_uv >= 0).all() and (out.pseudo_uv <= cfg.radar_px - 1).all()


def test_radar_encoder_needs_two_scans(tiny_cfg):
    cfg = tiny_cfg()
    with pytest.raises(ValueError, match=r"radar: expected at least 2 scans \(W\+1 >= 2\), got 1"):
        UnderTheRadar(cfg)(torch.rand(1, 1, 1, cfg.radar_px, cfg.radar_px))


def test_safe_atan2_has_finite_gradient_at_zero():
    y = torch.tensor([0.0, 1.0], dtype=torch.float64, requires_grad=True)
    x = torch.tensor([0.0, 1.0], dtype=torch.float64, requires_grad=True)
    out = safe_atan2(y, x)
    out.sum().backward()
    assert out[0].item() == 0.0 and out[1].item() == pytest.approx(torch.pi / 4)
    assert torch.isfinite(y.grad).all() and torch.isfinite(x.grad).all()


def test_gradcheck_spatial_softmax_keypoints():
    g = torch.Generator().manual_seed(6)
    logits = torch.randn(1, 1, 4, 4, generator=g, dtype=torch.float64, requires_grad=True)
    scores = torch.rand(1, 1, 4, 4, generator=g, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: spatial_softmax_keypoints(a, b, 2), (logits, scores))


def test_matcher_rejects_mismatched_descriptor_channels():
    with pytest.raises(ValueError, match=r"desc_map_tgt: expected shape \(B, C, h, w\) = \(1, 8, \*, \*\), got"):
        softmax_match(torch.zeros(1, 3, 8), torch.zeros(1, 4, 5, 5), 1, 0.01, 0)


def test_gradcheck_chunked_matcher_and_sampling():
    g = torch.Generator().manual_seed(7)
    desc = torch.randn(1, 3, 4, generator=g, dtype=torch.float64, requires_grad=True)
    desc_map = torch.randn(1, 4, 3, 3, generator=g, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda d, m: softmax_match(d, m, 2, 0.5, 2), (desc, desc_map))
    uv = torch.tensor([[[1.3, 2.6], [4.2, 0.7]]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda p, m: sample_at(m, p, 6), (uv, desc_map))
