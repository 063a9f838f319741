"""Self-supervised photometric loss of the camera encoder's optical flow (not in the paper).

The camera encoder's flow is never supervised by the pose loss directly: its pooled flow is one
input of a feature that reaches the pose only through the fusion, the temporal LSTM and the
head. At CPU budgets that signal did not teach it to match (the camera-only ablation is flat
across weathers, docs/RESULTS.md). This loss gives the flow a per-pixel signal from the images
alone, as unsupervised optical flow does: image k+1 warped back by the flow should look like
image k, and the flow should be smooth where the image is.

``L = mean_valid(|I_k - W(I_k1, F)| + |∇I_k - ∇W(I_k1, F)|) + smooth_weight * S(F)``

on grey images at ``1 / scale`` resolution (the flow, predicted at 1/8, is upsampled to it);
``S`` is the first-order smoothness of the flow, weighted by ``exp(-10 |∇I_k|)`` (edges may
break it). Pixels that the flow maps outside image k+1 and frames without two valid images are
left out. The gradient term keeps the loss meaningful under the dark or washed-out images of
night, fog and glare, where intensities alone differ little.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from network.shapes import check_shape

FLOW_DOWNSAMPLE = 8  # the camera encoder's flow is at 1/8 of the image resolution
_GREY = (0.299, 0.587, 0.114)


def _grey(images: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """``(N, 3, H, W)`` RGB in [0, 1] -> ``(N, 1, h, w)`` grey, area-downsampled to ``size``."""
    w = images.new_tensor(_GREY).view(1, 3, 1, 1)
    grey = (images * w).sum(1, keepdim=True)
    return F.interpolate(grey, size=size, mode="area") if grey.shape[-2:] != size else grey


def _gradients(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Forward differences along u and v (cropped to a common ``(h-1, w-1)``)."""
    return x[..., :-1, 1:] - x[..., :-1, :-1], x[..., 1:, :-1] - x[..., :-1, :-1]


def warp(image: torch.Tensor, flow: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Sample ``image`` ``(N, C, h, w)`` at ``x + flow(x)``; flow ``(N, 2, h, w)`` [px, (u, v)].

    Returns the warped image and a ``(N, 1, h, w)`` mask of the pixels that land inside."""
    n, _, h, w = image.shape
    v, u = torch.meshgrid(torch.arange(h, dtype=flow.dtype, device=flow.device),
                          torch.arange(w, dtype=flow.dtype, device=flow.device), indexing="ij")
    x = u + flow[:, 0]
    y = v + flow[:, 1]
    grid = torch.stack([2.0 * x / max(w - 1, 1) - 1.0, 2.0 * y / max(h - 1, 1) - 1.0], dim=-1)
    warped = F.grid_sample(image, grid, mode="bilinear", padding_mode="border", align_corners=True)
    inside = ((x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)).to(image.dtype)[:, None]
    return warped, inside


def photometric_flow_loss(camera: torch.Tensor, flow: torch.Tensor, frame_valid: torch.Tensor | None = None,
                          scale: int = 4, smooth_weight: float = 0.1) -> torch.Tensor:
    """The loss of the module docstring.

    Args:
        camera: ``(B, W+1, 3, H, W)`` RGB in [0, 1] (the network's input window).
        flow: ``(B, W, 2, H/8, W/8)`` from image k to k+1 in 1/8-resolution pixels (the camera
            encoder's output, ``RaciNetOutput.camera_flow``).
        frame_valid: ``(B, W)`` bool, frames whose two images are valid (None: all).
        scale: the loss is computed at ``1 / scale`` of the image resolution (1 <= scale <= 8).
        smooth_weight: weight of the edge-aware smoothness term.
    Returns:
        scalar loss (0 when no frame is valid).
    """
    check_shape("camera", camera, (None, None, 3, None, None), "(B, W+1, 3, H, W)")
    batch, n_images, _, height, width = camera.shape
    n_frames = n_images - 1
    check_shape("camera_flow", flow, (batch, n_frames, 2, height // FLOW_DOWNSAMPLE, width // FLOW_DOWNSAMPLE),
                "(B, W, 2, H/8, W/8)")
    if not 1 <= scale <= FLOW_DOWNSAMPLE:
        raise ValueError(f"photometric_flow_loss: scale must be in [1, {FLOW_DOWNSAMPLE}], got {scale}")
    size = (height // scale, width // scale)
    grey = _grey(camera.flatten(0, 1), size).reshape(batch, n_images, 1, *size)
    img0, img1 = grey[:, :-1].flatten(0, 1), grey[:, 1:].flatten(0, 1)  # (B*W, 1, h, w)
    flow_px = F.interpolate(flow.flatten(0, 1), size=size, mode="bilinear", align_corners=False)
    flow_px = flow_px * (FLOW_DOWNSAMPLE / scale)

    warped, inside = warp(img1, flow_px)
    valid = torch.ones(batch * n_frames, 1, 1, 1, dtype=inside.dtype, device=inside.device)
    if frame_valid is not None:
        check_shape("frame_valid", frame_valid, (batch, n_frames), "(B, W)")
        valid = frame_valid.reshape(-1, 1, 1, 1).to(inside.dtype)
        inside = inside * valid
    denom = inside.sum()
    if float(denom) == 0.0:
        return flow.sum() * 0.0  # keeps the graph connected
    photo = ((img0 - warped).abs() * inside).sum() / denom
    gu0, gv0 = _gradients(img0)
    gu1, gv1 = _gradients(warped)
    inside_g = inside[..., :-1, :-1]
    grad = (((gu0 - gu1).abs() + (gv0 - gv1).abs()) * inside_g).sum() / inside_g.sum().clamp_min(1.0)

    fu, fv = _gradients(flow_px)
    edge = torch.exp(-10.0 * (gu0.abs() + gv0.abs()))
    smooth_map = (fu.abs() + fv.abs()).sum(1, keepdim=True) * edge * valid
    smooth = smooth_map.sum() / (valid.sum() * smooth_map[0].numel())
    return photo + grad + smooth_weight * smooth
