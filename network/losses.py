"""Losses: the paper's weighted MSE, Gaussian NLL for the covariance (TLIO-style), radar SVD loss
and our radar correspondence loss.

Pose layout everywhere: ``(..., 6)`` ``[x, y, z, roll, pitch, yaw]`` [m, rad].

Schedule (TLIO): train with :func:`weighted_mse` for a warm-up, then switch to
:func:`gaussian_nll_diag` / :func:`gaussian_nll_full` (the covariance head gets no gradient during
the warm-up). :func:`raci_loss` combines them given ``use_nll``.
"""
from __future__ import annotations

import torch

from network.config import CovarianceMode
from network.inliers import inlier_labels, inlier_loss
from network.kabsch import radar_match_loss, radar_svd_loss
from network.photometric import photometric_flow_loss
from network.shapes import check_shape

POSE_DIM = 6
POSE_COMPONENTS = ("Δx", "Δy", "Δz", "Δroll", "Δpitch", "Δyaw")
_LOG_2PI = 1.8378770664093453


def loss_weights(targets: torch.Tensor, lam: float) -> torch.Tensor:
    """Per-component weights ``w_i = 1 / (|mean_i| + λ·std_i)`` from training targets.

    Args:
        targets: ``(N, 6)`` relative poses of the training set.
        lam: λ (>= 0).
    Returns:
        ``(6,)`` weights. ``std`` is the population standard deviation (divide by N).
    """
    check_shape("targets", targets, (None, POSE_DIM), "(N, 6)")
    if targets.shape[0] < 1:
        raise ValueError("targets: expected at least one training pose, got 0 rows")
    if lam < 0:
        raise ValueError(f"lam: expected >= 0, got {lam}")
    t = targets.double()
    denom = t.mean(0).abs() + lam * t.std(0, correction=0)
    if not (denom > 0).all():
        zero = [POSE_COMPONENTS[i] for i in range(POSE_DIM) if not denom[i] > 0]
        raise ValueError(f"loss_weights: |mean| + λ·std is 0 for {zero}; the weights would be infinite")
    return (1.0 / denom).to(targets.dtype)


def format_loss_weights(weights: torch.Tensor) -> str:
    """The weights as a two-row table like the paper's Table 1 (component names, values)."""
    check_shape("weights", weights, (POSE_DIM,), "(6,)")
    header = " | ".join(f"{name:>8}" for name in POSE_COMPONENTS)
    values = " | ".join(f"{float(w):8.2f}" for w in weights)
    rule = "-" * len(header)
    return f"{header}\n{rule}\n{values}"


def _check_pair(pred: torch.Tensor, target: torch.Tensor) -> None:
    if pred.shape != target.shape or pred.shape[-1] != POSE_DIM:
        raise ValueError(
            f"pose loss: expected pred and target of the same shape (..., 6), got "
            f"{tuple(pred.shape)} and {tuple(target.shape)}"
        )


def weighted_mse(pred: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """``mean over samples of Σ_i w_i (pred_i - target_i)²``. pred, target ``(..., 6)``; weights ``(6,)``."""
    _check_pair(pred, target)
    check_shape("weights", weights, (POSE_DIM,), "(6,)")
    return ((pred - target) ** 2 * weights).sum(-1).mean()


def gaussian_nll_diag(pred: torch.Tensor, target: torch.Tensor, log_var: torch.Tensor) -> torch.Tensor:
    """``mean over samples of Σ_i [e_i² / (2σ_i²) + ½ log σ_i²]`` (+ constant ``3 log 2π``).

    Args: pred, target, log_var ``(..., 6)``; log_var = ``log σ²``.
    """
    _check_pair(pred, target)
    _check_pair(log_var, target)
    err2 = (pred - target) ** 2
    return (0.5 * err2 * torch.exp(-log_var) + 0.5 * log_var).sum(-1).mean() + 0.5 * POSE_DIM * _LOG_2PI


def gaussian_nll_full(pred: torch.Tensor, target: torch.Tensor, cov: torch.Tensor) -> torch.Tensor:
    """``mean over samples of ½ eᵀ Σ⁻¹ e + ½ log det Σ`` (+ ``3 log 2π``). cov ``(..., 6, 6)`` SPD."""
    _check_pair(pred, target)
    if cov.shape != pred.shape + (POSE_DIM,):
        raise ValueError(f"cov: expected shape {tuple(pred.shape) + (POSE_DIM,)}, got {tuple(cov.shape)}")
    chol = torch.linalg.cholesky(cov.double())  # float64: covariances span ~1e7 in scale
    err = (pred - target).double().unsqueeze(-1)
    whitened = torch.linalg.solve_triangular(chol, err, upper=False)[..., 0]  # L⁻¹ e
    log_det = 2.0 * torch.log(torch.diagonal(chol, dim1=-2, dim2=-1)).sum(-1)
    nll = (0.5 * (whitened ** 2).sum(-1) + 0.5 * log_det).mean() + 0.5 * POSE_DIM * _LOG_2PI
    return nll.to(pred.dtype)


def raci_loss(
    pose: torch.Tensor,
    target: torch.Tensor,
    weights: torch.Tensor,
    use_nll: bool,
    log_var: torch.Tensor | None = None,
    cov: torch.Tensor | None = None,
    covariance: CovarianceMode = CovarianceMode.DIAG,
    radar_pose_aux: torch.Tensor | None = None,
    radar_target: torch.Tensor | None = None,
    radar_aux_weight: float = 0.0,
    nll_weight: float = 1.0,
    nll_detach_pose: bool = False,
    radar_matches: tuple[torch.Tensor, torch.Tensor] | None = None,
    radar_half_extent_m: float = 0.0,
    radar_match_weight: float = 0.0,
    camera: torch.Tensor | None = None,
    camera_flow: torch.Tensor | None = None,
    camera_frame_valid: torch.Tensor | None = None,
    camera_photometric_weight: float = 0.0,
    radar_inlier_logits: torch.Tensor | None = None,
    radar_inlier_weight: float = 0.0,
) -> dict[str, torch.Tensor]:
    """The training objective.

    ``total = (nll_weight * NLL if use_nll else weighted MSE) + radar_aux_weight * radar SVD loss
    + radar_match_weight * radar correspondence loss + camera_photometric_weight * photometric
    flow loss``.

    With ``nll_detach_pose`` the NLL sees the pose as a constant, so it trains only the
    covariance head, and the pose keeps the paper's weighted MSE throughout:
    ``total = weighted MSE + nll_weight * NLL(pose.detach()) + ...``. Without it the NLL's pose
    gradient ``e_i / σ_i²`` weights each component by its predicted precision; rotations
    (σ² ~ 1e-5 rad²) then outweigh the forward translation (σ² ~ 0.1 m²) ~10⁴ : 1.

    Args:
        pose, target: ``(B, W, 6)``; weights ``(6,)`` from :func:`loss_weights`.
        use_nll: False during the MSE warm-up.
        log_var ``(B, W, 6)`` (diag) or cov ``(B, W, 6, 6)`` (full), needed when ``use_nll``.
        radar_pose_aux, radar_target: ``(B, W, 3)`` ``[t_x, t_y, yaw]`` in the radar frame; used when
            ``radar_aux_weight > 0``.
        radar_matches: ``(keypoints_m, pseudo_m)``, each ``(B, W, N, 2)`` [m] (the network's
            ``radar_keypoints_m`` / ``radar_pseudo_m``), with ``radar_half_extent_m``; used with
            ``radar_target`` when ``radar_match_weight > 0`` (:func:`network.kabsch.radar_match_loss`).
        camera ``(B, W+1, 3, H, W)``, camera_flow ``(B, W, 2, H/8, W/8)`` (the network's
            ``camera_flow``), camera_frame_valid ``(B, W)``: used when
            ``camera_photometric_weight > 0`` (:func:`network.photometric.photometric_flow_loss`).
        radar_inlier_logits ``(B, W, N)`` (the network's, ``pose_prior=imu_radar``): with
            ``radar_matches``, ``radar_target`` and ``radar_half_extent_m``, the binary
            cross-entropy of each match's inlier logit against the true motion's label
            (:func:`network.inliers.inlier_loss`), used when ``radar_inlier_weight > 0``.
    Returns:
        dict with ``total``, ``mse`` and, when computed, ``nll``, ``radar_svd``, ``radar_match``,
        ``radar_inlier`` and ``camera_photo``.
    """
    terms = {"mse": weighted_mse(pose, target, weights)}
    total = terms["mse"]
    if use_nll:
        nll_pose = pose.detach() if nll_detach_pose else pose
        if CovarianceMode(covariance) is CovarianceMode.FULL:
            if cov is None:
                raise ValueError("raci_loss: use_nll with covariance='full' needs cov (B, W, 6, 6)")
            terms["nll"] = gaussian_nll_full(nll_pose, target, cov)
        else:
            if log_var is None:
                raise ValueError("raci_loss: use_nll with covariance='diag' needs log_var (B, W, 6)")
            terms["nll"] = gaussian_nll_diag(nll_pose, target, log_var)
        total = nll_weight * terms["nll"] + (terms["mse"] if nll_detach_pose else 0.0)
    if radar_aux_weight > 0:
        if radar_pose_aux is None or radar_target is None:
            raise ValueError("raci_loss: radar_aux_weight > 0 needs radar_pose_aux and radar_target (B, W, 3)")
        terms["radar_svd"] = radar_svd_loss(radar_pose_aux, radar_target)
        total = total + radar_aux_weight * terms["radar_svd"]
    if radar_match_weight > 0:
        if radar_matches is None or radar_target is None:
            raise ValueError("raci_loss: radar_match_weight > 0 needs radar_matches (keypoints_m, "
                             "pseudo_m) and radar_target")
        terms["radar_match"] = radar_match_loss(radar_matches[0], radar_matches[1], radar_target,
                                                radar_half_extent_m)
        total = total + radar_match_weight * terms["radar_match"]
    if radar_inlier_weight > 0:
        if radar_inlier_logits is None or radar_matches is None or radar_target is None:
            raise ValueError("raci_loss: radar_inlier_weight > 0 needs radar_inlier_logits, radar_matches "
                             "and radar_target")
        labels, valid = inlier_labels(radar_matches[0].detach(), radar_matches[1].detach(), radar_target,
                                      radar_half_extent_m)
        terms["radar_inlier"] = inlier_loss(radar_inlier_logits, labels, valid)
        total = total + radar_inlier_weight * terms["radar_inlier"]
    if camera_photometric_weight > 0:
        if camera is None or camera_flow is None:
            raise ValueError("raci_loss: camera_photometric_weight > 0 needs camera (B, W+1, 3, H, W) "
                             "and camera_flow (B, W, 2, H/8, W/8)")
        terms["camera_photo"] = photometric_flow_loss(camera, camera_flow, camera_frame_valid)
        total = total + camera_photometric_weight * terms["camera_photo"]
    terms["total"] = total
    return terms
