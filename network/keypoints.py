"""Under the Radar's keypoint extraction (spatial softmax per patch) and softmax matcher.

Coordinates are pixel coordinates ``[u = column, v = row]`` of the full-resolution ``(P, P)``
radar image, pixel centres at integers. Maps at a coarser stride ``s`` have cell ``a`` centred on
pixel ``s * a + (s - 1) / 2`` (``align_corners=False`` resizing).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch.utils.checkpoint import checkpoint

from network.shapes import check_shape


def pixel_grid(height: int, width: int, stride: int, like: torch.Tensor) -> torch.Tensor:
    """``(height * width, 2)`` full-resolution ``[u, v]`` centres of the cells of a stride map."""
    offset = (stride - 1) / 2.0
    v = torch.arange(height, dtype=like.dtype, device=like.device) * stride + offset
    u = torch.arange(width, dtype=like.dtype, device=like.device) * stride + offset
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    return torch.stack([uu, vv], dim=-1).reshape(-1, 2)


def spatial_softmax_keypoints(
    detector_logits: torch.Tensor, scores: torch.Tensor, patch_px: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """One keypoint per non-overlapping ``patch_px`` patch: softmax-weighted mean pixel.

    Args:
        detector_logits: ``(B, 1, P, P)`` raw detector map.
        scores: ``(B, 1, P, P)`` score map in [0, 1].
        patch_px: patch side p (P multiple of p).
    Returns:
        keypoints_uv: ``(B, N, 2)`` ``[u, v]`` pixels, N = (P/p)^2, patches in row-major order;
        keypoint_scores: ``(B, N)`` softmax-weighted score of each patch.
    """
    check_shape("detector_logits", detector_logits, (None, 1, None, None), "(B, 1, P, P)")
    batch, _, side, _ = detector_logits.shape
    check_shape("scores", scores, (batch, 1, side, side), "(B, 1, P, P)")
    cells = side // patch_px

    def patches(x: torch.Tensor) -> torch.Tensor:  # (B, 1, P, P) -> (B, N, p*p)
        x = x.reshape(batch, cells, patch_px, cells, patch_px).permute(0, 1, 3, 2, 4)
        return x.reshape(batch, cells * cells, patch_px * patch_px)

    prob = torch.softmax(patches(detector_logits), dim=-1)  # (B, N, p*p)
    grid_uv = pixel_grid(side, side, 1, detector_logits).reshape(1, side, side, 2)
    grid_u = patches(grid_uv[..., 0].unsqueeze(1).expand(batch, 1, side, side))
    grid_v = patches(grid_uv[..., 1].unsqueeze(1).expand(batch, 1, side, side))
    keypoints_uv = torch.stack([(prob * grid_u).sum(-1), (prob * grid_v).sum(-1)], dim=-1)
    keypoint_scores = (prob * patches(scores)).sum(-1)
    return keypoints_uv, keypoint_scores


def sample_at(feature_map: torch.Tensor, uv_px: torch.Tensor, image_px: int) -> torch.Tensor:
    """Bilinear sample of a map (any stride) at full-resolution pixel coordinates.

    Args:
        feature_map: ``(B, C, h, w)`` map covering the ``(image_px, image_px)`` image.
        uv_px: ``(B, N, 2)`` ``[u, v]`` full-resolution pixels.
    Returns:
        ``(B, N, C)``.
    """
    grid = (2.0 * (uv_px + 0.5) / image_px - 1.0).unsqueeze(2)  # (B, N, 1, 2), align_corners=False
    out = F.grid_sample(feature_map, grid, mode="bilinear", padding_mode="border", align_corners=False)
    return out[..., 0].transpose(1, 2)


def _match_block(
    desc_kp: torch.Tensor, desc_tgt: torch.Tensor, cells_uv: torch.Tensor, inv_temperature: float
) -> torch.Tensor:
    """Softmax-weighted mean target cell for a block of keypoints: ``(B, n, C) -> (B, n, 4)``
    ``[u, v, spread, lse]``: the pseudo-point [px], the variance of the softmax around it
    (``Σ_j p_ij |uv_j - uv_i|²`` [px²], the match's confidence: small for a single sharp peak)
    and ``logsumexp_j`` of the logits (the normaliser of the target-cell classification)."""
    logits = (desc_kp @ desc_tgt) * inv_temperature  # (B, n, cells) = d_i · D_j / T
    prob = torch.softmax(logits, dim=-1)
    uv = prob @ cells_uv  # pseudo-point = Σ_j p_ij uv_j
    second = prob @ (cells_uv * cells_uv).sum(-1, keepdim=True)  # Σ_j p_ij |uv_j|²
    spread = (second - (uv * uv).sum(-1, keepdim=True)).clamp_min(0.0)
    return torch.cat([uv, spread, torch.logsumexp(logits, dim=-1, keepdim=True)], dim=-1)


def softmax_match(
    desc_kp: torch.Tensor,
    desc_map_tgt: torch.Tensor,
    stride: int,
    temperature: float,
    chunk: int,
    with_stats: bool = False,
) -> torch.Tensor:
    """Pseudo-points of keypoints in the target scan (dense softmax matcher).

    Cost: ``B x N x cells x C`` multiply-adds with ``cells = (P / stride)^2``; the ``(n, cells)``
    probability block is the memory peak. With ``0 < chunk < N`` the keypoints are matched in blocks
    of ``chunk`` and each block is recomputed in backward (activation checkpointing), so autograd
    keeps only ``B x N x 2`` outputs rather than ``B x N x cells`` probabilities.

    Args:
        desc_kp: ``(B, N, C)`` L2-normalised keypoint descriptors (source scan).
        desc_map_tgt: ``(B, C, h, w)`` L2-normalised target descriptor map at ``stride``.
        stride: target map stride w.r.t. the full-resolution image.
        temperature: softmax temperature (0.01 in the paper).
        chunk: keypoints per block; 0 = all at once.
        with_stats: also return each match's softmax spread and logsumexp.
    Returns:
        ``(B, N, 2)`` pseudo-points ``[u, v]`` in full-resolution pixels; with ``with_stats``
        ``(B, N, 4)`` ``[u, v, spread px², logsumexp]`` (see :func:`_match_block`).
    """
    check_shape("desc_kp", desc_kp, (None, None, None), "(B, N, C)")
    batch, n_kp, channels = desc_kp.shape
    check_shape("desc_map_tgt", desc_map_tgt, (batch, channels, None, None), "(B, C, h, w)")
    height, width = desc_map_tgt.shape[-2:]
    desc_tgt = desc_map_tgt.reshape(batch, channels, height * width)
    cells_uv = pixel_grid(height, width, stride, desc_kp)  # (cells, 2)
    inv_t = 1.0 / temperature
    if chunk <= 0 or chunk >= n_kp:
        out = _match_block(desc_kp, desc_tgt, cells_uv, inv_t)
        return out if with_stats else out[..., :2]
    blocks = []
    for start in range(0, n_kp, chunk):
        block = desc_kp[:, start:start + chunk]
        if torch.is_grad_enabled():
            blocks.append(checkpoint(_match_block, block, desc_tgt, cells_uv, inv_t, use_reentrant=False))
        else:
            blocks.append(_match_block(block, desc_tgt, cells_uv, inv_t))
    out = torch.cat(blocks, dim=1)
    return out if with_stats else out[..., :2]
