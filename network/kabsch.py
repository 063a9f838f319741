"""Weighted 2-D rigid alignment (Kabsch / weighted SVD) and radar pixel <-> metre geometry.

The radar cartesian image convention (docs/ARCHITECTURE.md): row ``i``, column ``j`` of a
``(P, P)`` image at ``res`` m/px is the radar-frame point ``x = (P/2 - 0.5 - i) * res`` (forward),
``y = (j - P/2 + 0.5) * res`` (right). The radar frame is x forward, y right, z down, so a planar
rotation of ``(x, y)`` by ``yaw`` is a right-handed rotation about the radar's z (down) axis.

Weighted Kabsch in 2-D: minimise ``sum_i w_i |R(yaw) a_i - b_i|^2`` over centred points. With
``C = sum w (a . b)`` and ``S = sum w (a x b)`` the optimum is ``yaw = atan2(S, C)``; this is exactly
the SVD solution ``R = V diag(1, det(V U^T)) U^T`` of ``H = sum w a b^T`` (a proper rotation),
written in closed form so that its gradient is smooth (no SVD gradient with near-equal singular
values).
"""
from __future__ import annotations

import torch

from network.shapes import check_shape

_EPS = 1e-9
_R2_EPS = 1e-12  # below this x^2 + y^2 the angle of (x, y) is defined as 0


def at_least_fp32(x: torch.Tensor) -> torch.Tensor:
    """``x`` in float32 if it is a half/bfloat16 tensor (autocast output), else unchanged."""
    return x.float() if x.dtype in (torch.float16, torch.bfloat16) else x


def safe_atan2(y: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``atan2(y, x)``, 0 where ``x^2 + y^2 < 1e-12``, with finite gradients everywhere."""
    tiny = x * x + y * y < _R2_EPS
    x_safe = torch.where(tiny, torch.ones_like(x), x)
    y_safe = torch.where(tiny, torch.zeros_like(y), y)
    return torch.where(tiny, torch.zeros_like(x), torch.atan2(y_safe, x_safe))


def pixel_to_metres(uv_px: torch.Tensor, radar_px: int, res_m: float) -> torch.Tensor:
    """Image coordinates to radar-frame metres.

    Args:
        uv_px: ``(..., 2)`` ``[u = column j, v = row i]`` in pixels (pixel centres at integers).
        radar_px: image side P.
        res_m: resolution [m/px].
    Returns:
        ``(..., 2)`` ``[x_fwd, y_right]`` [m] in the radar frame.
    """
    centre_px = radar_px / 2.0 - 0.5
    x_m = (centre_px - uv_px[..., 1]) * res_m
    y_m = (uv_px[..., 0] - centre_px) * res_m
    return torch.stack([x_m, y_m], dim=-1)


def metres_to_pixel(xy_m: torch.Tensor, radar_px: int, res_m: float) -> torch.Tensor:
    """Inverse of :func:`pixel_to_metres`: ``(..., 2)`` ``[x_fwd, y_right]`` [m] -> ``[u, v]`` [px]."""
    centre_px = radar_px / 2.0 - 0.5
    return torch.stack([xy_m[..., 1] / res_m + centre_px, centre_px - xy_m[..., 0] / res_m], dim=-1)


def yaw_to_matrix(yaw_rad: torch.Tensor) -> torch.Tensor:
    """``(...,)`` yaw [rad] -> ``(..., 2, 2)`` rotation ``[[c, -s], [s, c]]``."""
    c, s = torch.cos(yaw_rad), torch.sin(yaw_rad)
    return torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)


def weighted_kabsch_2d(
    src_m: torch.Tensor, tgt_m: torch.Tensor, weights: torch.Tensor
) -> torch.Tensor:
    """Rigid motion ``tgt ≈ R(yaw) src + t`` from weighted correspondences.

    Args:
        src_m: ``(B, N, 2)`` source points [m].
        tgt_m: ``(B, N, 2)`` target points [m].
        weights: ``(B, N)`` non-negative weights (need not sum to 1).
    Returns:
        ``(B, 3)`` ``[t_x, t_y, yaw]`` [m, m, rad] with ``yaw`` in (-pi, pi].
    """
    check_shape("src_m", src_m, (None, None, 2), "(B, N, 2)")
    batch, n_points = src_m.shape[:2]
    check_shape("tgt_m", tgt_m, (batch, n_points, 2), "(B, N, 2)")
    check_shape("weights", weights, (batch, n_points), "(B, N)")
    with torch.autocast(device_type=src_m.device.type, enabled=False):  # fp32 under bf16 autocast
        return _weighted_kabsch_2d(at_least_fp32(src_m), at_least_fp32(tgt_m), at_least_fp32(weights))


def _weighted_kabsch_2d(src_m: torch.Tensor, tgt_m: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    w = weights / (weights.sum(dim=1, keepdim=True) + _EPS)  # (B, N), sums to 1
    centroid_src = (w[..., None] * src_m).sum(dim=1)  # (B, 2)
    centroid_tgt = (w[..., None] * tgt_m).sum(dim=1)
    a = src_m - centroid_src[:, None]
    b = tgt_m - centroid_tgt[:, None]
    cos_term = (w * (a * b).sum(-1)).sum(-1)  # C = Σ w a·b
    sin_term = (w * (a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])).sum(-1)  # S = Σ w a×b
    yaw = safe_atan2(sin_term, cos_term)  # argmax_yaw Σ w b·R(yaw)a (0 if degenerate)
    rot = yaw_to_matrix(yaw)  # (B, 2, 2)
    t = centroid_tgt - (rot @ centroid_src[..., None])[..., 0]  # t = c_tgt - R c_src
    return torch.cat([t, yaw[:, None]], dim=-1)


def radar_svd_loss(pose_aux: torch.Tensor, target: torch.Tensor, rot_weight: float = 10.0) -> torch.Tensor:
    """Under the Radar's pose loss ``L1(t - t_gt) + rot_weight * L1(R^T R_gt - I)`` in 2-D.

    Args:
        pose_aux: ``(..., 3)`` predicted ``[t_x, t_y, yaw]`` [m, m, rad] (radar frame).
        target: ``(..., 3)`` ground truth, same layout.
    Returns:
        scalar: mean absolute translation error plus ``rot_weight`` times the mean absolute entry
        of ``R^T R_gt - I``.
    """
    if pose_aux.shape != target.shape or pose_aux.shape[-1] != 3:
        raise ValueError(
            f"radar_svd_loss: expected pose_aux and target of shape (..., 3), got "
            f"{tuple(pose_aux.shape)} and {tuple(target.shape)}"
        )
    t_err = (pose_aux[..., :2] - target[..., :2]).abs().mean()
    rot = yaw_to_matrix(pose_aux[..., 2])
    rot_gt = yaw_to_matrix(target[..., 2])
    eye = torch.eye(2, dtype=rot.dtype, device=rot.device)
    r_err = (rot.transpose(-1, -2) @ rot_gt - eye).abs().mean()
    return t_err + rot_weight * r_err


def position_in_next_scan(points_m: torch.Tensor, motion: torch.Tensor) -> torch.Tensor:
    """Where points of scan k lie in scan k+1, given ``T_k_k1`` (``p_k = R p_k1 + t``).

    Args:
        points_m: ``(..., N, 2)`` points in the radar frame of scan k [m].
        motion: ``(..., 3)`` ``[t_x, t_y, yaw]`` of ``T_k_k1`` [m, m, rad].
    Returns:
        ``(..., N, 2)`` ``R^T (p_k - t)`` [m].
    """
    rot = yaw_to_matrix(motion[..., 2])[..., None, :, :]  # (..., 1, 2, 2)
    offset = points_m - motion[..., None, :2]  # p_k - t
    return (offset[..., None, :] @ rot)[..., 0, :]  # row vector (p_k - t)^T R = (R^T (p_k - t))^T


def radar_match_loss(
    keypoints_m: torch.Tensor,
    pseudo_m: torch.Tensor,
    target: torch.Tensor,
    half_extent_m: float,
    delta_m: float = 1.0,
) -> torch.Tensor:
    """Correspondence supervision of the softmax matcher from the true motion (not in the paper).

    Under the Radar learns its descriptors only through the SVD pose, i.e. through 3 numbers per
    frame pooled over all matches; this loss tells every keypoint where its match is. With
    ``T_k_k1`` = ``target`` (``p_k = R p_k1 + t``) the true position in scan k+1 of keypoint
    ``p_k`` is ``R^T (p_k - t)``; the loss is the Huber distance (``delta_m``, per axis, summed
    over x and y) of the pseudo-point to it, averaged over the keypoints whose true position is
    still inside the image (``|x|, |y| < half_extent_m``).

    Args:
        keypoints_m: ``(..., N, 2)`` keypoints of scan k in the radar frame [m].
        pseudo_m: ``(..., N, 2)`` their pseudo-points in scan k+1 [m].
        target: ``(..., 3)`` true ``[t_x, t_y, yaw]`` of ``T_k_k1`` [m, m, rad].
        half_extent_m: half the side of the radar image [m].
        delta_m: Huber threshold [m].
    Returns:
        scalar (0 when no keypoint stays in view).
    """
    if keypoints_m.shape != pseudo_m.shape or keypoints_m.shape[-1] != 2 or keypoints_m.dim() < 2:
        raise ValueError(
            f"radar_match_loss: expected keypoints_m and pseudo_m of the same shape (..., N, 2), got "
            f"{tuple(keypoints_m.shape)} and {tuple(pseudo_m.shape)}"
        )
    if target.shape != keypoints_m.shape[:-2] + (3,):
        raise ValueError(
            f"radar_match_loss: expected target of shape {tuple(keypoints_m.shape[:-2]) + (3,)}, "
            f"got {tuple(target.shape)}"
        )
    if not half_extent_m > 0 or not delta_m > 0:
        raise ValueError(f"radar_match_loss: half_extent_m and delta_m must be > 0, got "
                         f"{half_extent_m} and {delta_m}")
    true_k1 = position_in_next_scan(keypoints_m, target)
    in_view = (true_k1.abs() < half_extent_m).all(-1).to(pseudo_m.dtype)
    err = torch.nn.functional.huber_loss(pseudo_m, true_k1, reduction="none", delta=delta_m).sum(-1)
    return (err * in_view).sum() / in_view.sum().clamp(min=1.0)
