"""The radar encoder really learns: Under the Radar trained with its SVD loss, or with the
correspondence loss, recovers planar shifts."""
from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from network.kabsch import pixel_to_metres, radar_match_loss, radar_svd_loss
from network.radar_encoders.under_the_radar import UnderTheRadar

SIDE, MARGIN, MAX_SHIFT_PX = 32, 8, 3


def _shifted_pairs(n: int, res_m: float, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Sparse blob scenes and the same scene seen from a radar moved by an integer pixel shift.

    Scan k+1 row r shows scan k's row r + dr (content moves up = the radar moved backward), so
    ``T_k_k1`` has ``t_x = -dr * res``; column c shows column c + dc: ``t_y = +dc * res``.
    """
    full = SIDE + 2 * MARGIN
    scene = (torch.rand(n, 1, full, full, generator=g) > 0.93).float()
    scene = F.max_pool2d(scene, 3, 1, 1) * torch.rand(n, 1, full, full, generator=g)
    shifts = torch.randint(-MAX_SHIFT_PX, MAX_SHIFT_PX + 1, (n, 2), generator=g)
    s0 = scene[:, :, MARGIN:MARGIN + SIDE, MARGIN:MARGIN + SIDE]
    s1 = torch.stack([
        scene[i, :, MARGIN + dr:MARGIN + dr + SIDE, MARGIN + dc:MARGIN + dc + SIDE] for i, (dr, dc) in enumerate(shifts.tolist())
    ])
    target = torch.stack([-shifts[:, 0] * res_m, shifts[:, 1] * res_m, torch.zeros(n)], -1).float()
    return torch.stack([s0, s1], 1), target[:, None]


@pytest.mark.slow
def test_radar_encoder_learns_translation_with_the_svd_loss(tiny_cfg):
    cfg = tiny_cfg(radar_px=SIDE, radar_patch_px=8, radar_unet_channels=(8, 16, 32), radar_match_temperature=0.01)
    enc = UnderTheRadar(cfg)
    opt = torch.optim.Adam(enc.parameters(), lr=1e-3)
    g = torch.Generator().manual_seed(1)
    for _ in range(160):
        scans, target = _shifted_pairs(8, cfg.radar_res_m, g)
        loss = radar_svd_loss(enc(scans).pose, target)
        opt.zero_grad()
        loss.backward()
        opt.step()
    scans, target = _shifted_pairs(32, cfg.radar_res_m, torch.Generator().manual_seed(99))
    with torch.no_grad():
        err_m = (enc(scans).pose[..., :2] - target[..., :2]).abs().mean()
    baseline_m = target[..., :2].abs().mean()  # predicting no motion (0.89 m); trained: ~0.09 m
    assert err_m < 0.3 * baseline_m, (err_m.item(), baseline_m.item())


@pytest.mark.slow
def test_correspondence_loss_teaches_the_matcher(tiny_cfg):
    """Trained with the correspondence loss alone, the softmax matcher finds each keypoint's true
    match, and the SVD pose (never supervised here) follows from the matches."""
    cfg = tiny_cfg(radar_px=SIDE, radar_patch_px=8, radar_unet_channels=(8, 16, 32), radar_match_temperature=0.01)
    half_m = 0.5 * SIDE * cfg.radar_res_m
    enc = UnderTheRadar(cfg)
    opt = torch.optim.Adam(enc.parameters(), lr=1e-3)
    g = torch.Generator().manual_seed(1)

    def match_error(scans, target):
        out = enc(scans)
        kp_m = pixel_to_metres(out.keypoints_uv, SIDE, cfg.radar_res_m)
        ps_m = pixel_to_metres(out.pseudo_uv, SIDE, cfg.radar_res_m)
        return out, kp_m, ps_m, radar_match_loss(kp_m, ps_m, target, half_m)

    for _ in range(120):
        scans, target = _shifted_pairs(8, cfg.radar_res_m, g)
        loss = match_error(scans, target)[3]
        opt.zero_grad()
        loss.backward()
        opt.step()
    scans, target = _shifted_pairs(32, cfg.radar_res_m, torch.Generator().manual_seed(99))
    with torch.no_grad():
        out, kp_m, ps_m, _ = match_error(scans, target)
    true_k1 = kp_m - target[..., None, :2]  # no rotation in these pairs
    dist_m = (ps_m - true_k1).norm(dim=-1)
    shift_m = target[..., :2].norm(dim=-1).mean()
    assert dist_m.median() < 0.3 * shift_m, (dist_m.median().item(), shift_m.item())
    err_m = (out.pose[..., :2] - target[..., :2]).abs().mean()
    assert err_m < 0.3 * target[..., :2].abs().mean(), err_m.item()
