"""The photometric flow loss of the camera encoder: known shifts, learning a flow, bad input."""
from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from network.photometric import photometric_flow_loss, warp

H, W = 128, 160


def _texture(blur_px: float = 2.5, seed: int = 0) -> torch.Tensor:
    """A smooth random RGB texture (1, 3, H + 32, W + 32) in [0, 1] (margin for shifting)."""
    g = torch.Generator().manual_seed(seed)
    r = int(3 * blur_px)
    noise = torch.rand(1, 3, H + 32 + 2 * r, W + 32 + 2 * r, generator=g)
    k = torch.exp(-0.5 * (torch.arange(-r, r + 1, dtype=torch.float32) / blur_px) ** 2)
    k = (k / k.sum())
    blurred = F.conv2d(noise.reshape(3, 1, *noise.shape[-2:]), k.view(1, 1, 1, -1))
    blurred = F.conv2d(blurred, k.view(1, 1, -1, 1)).reshape(1, 3, H + 32, W + 32)
    lo, hi = blurred.min(), blurred.max()
    return (blurred - lo) / (hi - lo)


def _pair(du: int, dv: int, blur_px: float = 2.5) -> torch.Tensor:
    """``(1, 2, 3, H, W)``: image 1 is image 0 with its content moved by (du, dv) px, so the
    true flow from image 0 to image 1 is (du, dv) everywhere."""
    tex = _texture(blur_px)
    img0 = tex[..., 16:16 + H, 16:16 + W]
    img1 = tex[..., 16 - dv:16 - dv + H, 16 - du:16 - du + W]
    return torch.stack([img0, img1], dim=1)


def _flow(du: float, dv: float, batch: int = 1, frames: int = 1) -> torch.Tensor:
    """Constant flow in 1/8-resolution pixels, ``(B, W, 2, H/8, W/8)``."""
    f = torch.zeros(batch, frames, 2, H // 8, W // 8)
    f[:, :, 0], f[:, :, 1] = du / 8.0, dv / 8.0
    return f


def test_true_flow_explains_the_pair():
    cam = _pair(8, -4)
    right = photometric_flow_loss(cam, _flow(8, -4), smooth_weight=0.0)
    zero = photometric_flow_loss(cam, _flow(0, 0), smooth_weight=0.0)
    half = photometric_flow_loss(cam, _flow(4, -2), smooth_weight=0.0)
    assert float(right) < 1e-3
    assert float(zero) > float(half) > 10 * float(right)


def test_warp_recovers_image_and_masks_outside():
    cam = _pair(8, 0)
    flow = torch.full((1, 2, H, W), 0.0)
    flow[:, 0] = 8.0
    warped, inside = warp(cam[:, 1], flow)
    np.testing.assert_allclose(warped[..., : W - 8].numpy(), cam[:, 0, ..., : W - 8].numpy(), atol=1e-5)
    assert float(inside[..., W - 7:].max()) == 0.0 and float(inside[..., : W - 8].min()) == 1.0


def test_loss_teaches_a_flow_field():
    """Gradient descent on a free flow field from zero finds the true shift (1 px and 0.5 px at
    1/8 resolution; a photometric loss only sees as far as the texture is smooth, which is why
    the encoder's correlation search finds the large motions)."""
    cam = _pair(8, 4, blur_px=8.0)
    flow = torch.zeros(1, 1, 2, H // 8, W // 8, requires_grad=True)
    opt = torch.optim.Adam([flow], lr=0.05)
    for _ in range(300):
        opt.zero_grad()
        photometric_flow_loss(cam, flow, smooth_weight=0.1).backward()
        opt.step()
    inner = flow.detach()[0, 0, :, 2:-2, 2:-2]  # borders see pixels that leave the image
    assert abs(float(inner[0].median()) - 1.0) < 0.1 and abs(float(inner[1].median()) - 0.5) < 0.1


def test_invalid_frames_are_left_out():
    cam = torch.cat([_pair(8, 0), _pair(8, 0)[:, 1:]], dim=1)  # 3 images, frame 1 has no motion
    flow = torch.cat([_flow(8, 0), _flow(8, 0)], dim=1).requires_grad_(True)
    both = photometric_flow_loss(cam, flow, smooth_weight=0.0).detach()
    only_first = photometric_flow_loss(cam, flow, torch.tensor([[True, False]]), smooth_weight=0.0).detach()
    assert float(only_first) < 1e-3 < float(both)
    none = photometric_flow_loss(cam, flow, torch.tensor([[False, False]]))
    none.backward()
    assert float(none.detach()) == 0.0 and flow.grad is not None


def test_bad_shapes_are_clear_errors():
    cam = _pair(0, 0)
    with pytest.raises(ValueError, match=r"camera_flow: expected shape"):
        photometric_flow_loss(cam, torch.zeros(1, 1, 2, H // 4, W // 4))
    with pytest.raises(ValueError, match=r"scale must be in \[1, 8\]"):
        photometric_flow_loss(cam, _flow(0, 0), scale=16)
    with pytest.raises(ValueError, match=r"frame_valid: expected shape"):
        photometric_flow_loss(cam, _flow(0, 0), torch.ones(1, 3, dtype=torch.bool))
