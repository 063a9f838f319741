"""Radar match inliers at a known rotation, and the translation they agree on.

With the frame's rotation known (the gyro's yaw, ``network.prior``), every match
``(p_k, p_k1)`` of the radar encoder votes for one translation ``v = p_k - R(yaw) p_k1``
(``p_k = R p_k1 + t``, i.e. ``T_k_k1`` in the radar frame). Right matches agree (their votes
cluster at the true ``t``), wrong ones scatter, so the consensus is the mode of the votes: the
vote of highest kernel density (Gaussian kernel of ``VOTE_SIGMA_M``), a Hough transform in
translation.

An inlier classifier (a small MLP) turns each match's evidence — its distance to the mode, the
density of its vote, keypoint and pseudo-point scores, descriptor similarity, softmax spread
and range — into an inlier probability ``p_i``, trained with a binary cross-entropy against the
labels of the true motion (:func:`inlier_labels`). Its logit starts at the kernel's
``-½ (r_i / σ)²`` (plus a constant) and the MLP's last layer at zero, so an untrained
classifier already gives the one-step mean shift around the mode. The translation is the
weighted fit at the known rotation, ``t = Σ p_i v_i / Σ p_i`` (the weighted SVD with its yaw
fixed), and the fit's quality (:data:`N_QUALITY` numbers per frame) goes to the fusion and the
heads.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from network.kabsch import at_least_fp32, position_in_next_scan, yaw_to_matrix

VOTE_SIGMA_M = 1.0  # kernel width of the translation votes [m] (2 cells of the matching map)
INLIER_RADIUS_M = 1.0  # a match is an inlier when its pseudo-point is this close to the truth [m]
N_MATCH_FEATURES = 7
N_QUALITY = 5  # [inlier share, residual rms m, density at the mode, mean spread m, |Δyaw| deg]
_EPS = 1e-6


def translation_votes(keypoints_m: torch.Tensor, pseudo_m: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """``v_i = p_k,i - R(yaw) p_k1,i``. keypoints_m, pseudo_m ``(..., N, 2)``, yaw ``(...)`` -> ``(..., N, 2)``."""
    rot = yaw_to_matrix(yaw)[..., None, :, :]  # (..., 1, 2, 2)
    return keypoints_m - (rot @ pseudo_m[..., None])[..., 0]


def vote_density(votes: torch.Tensor, mask: torch.Tensor, sigma_m: float = VOTE_SIGMA_M) -> torch.Tensor:
    """Kernel density of each vote among the masked votes, in [0, 1]: ``Σ_j m_j k_ij / Σ_j m_j``.

    votes ``(..., N, 2)``, mask ``(..., N)`` (weights >= 0) -> ``(..., N)``.
    """
    d2 = ((votes[..., :, None, :] - votes[..., None, :, :]) ** 2).sum(-1)  # (..., N, N)
    kernel = torch.exp(-0.5 * d2 / sigma_m ** 2)
    return (kernel * mask[..., None, :]).sum(-1) / mask.sum(-1, keepdim=True).clamp_min(_EPS)


def consensus_mode(votes: torch.Tensor, mask: torch.Tensor, sigma_m: float = VOTE_SIGMA_M
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """The masked vote of highest density and every vote's density.

    Returns mode ``(..., 2)`` [m] and density ``(..., N)``.
    """
    density = vote_density(votes, mask, sigma_m)
    best = torch.where(mask > 0, density, torch.full_like(density, -1.0)).argmax(-1)  # (...)
    mode = torch.gather(votes, -2, best[..., None, None].expand(*best.shape, 1, 2))[..., 0, :]
    return mode, density


def inlier_labels(keypoints_m: torch.Tensor, pseudo_m: torch.Tensor, target: torch.Tensor,
                  half_extent_m: float, radius_m: float = INLIER_RADIUS_M
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Which matches are right, from the true motion.

    Args:
        keypoints_m, pseudo_m: ``(..., N, 2)`` matches [m] (radar frame of scan k and k+1).
        target: ``(..., 3)`` true ``[t_x, t_y, yaw]`` of ``T_k_k1`` [m, m, rad].
        half_extent_m: half the side of the radar image [m].
        radius_m: a match is an inlier when ``|pseudo - R^T (p_k - t)| < radius_m``.
    Returns:
        labels ``(..., N)`` float in {0, 1}; valid ``(..., N)`` float: 1 where the true
        position stays inside the image (elsewhere no right match exists to be found).
    """
    true_k1 = position_in_next_scan(keypoints_m, target)
    valid = (true_k1.abs() < half_extent_m).all(-1).to(pseudo_m.dtype)
    labels = ((pseudo_m - true_k1).norm(dim=-1) < radius_m).to(pseudo_m.dtype)
    return labels, valid


@dataclass
class InlierFit:
    """The classifier's output for ``(..., N)`` matches."""

    logits: torch.Tensor  # (..., N) inlier logits
    prob: torch.Tensor  # (..., N) inlier probabilities (0 outside the range mask)
    translation: torch.Tensor  # (..., 2) [t_x, t_y] of T_k_k1 at the given yaw [m]
    quality: torch.Tensor  # (..., N_QUALITY)


class InlierClassifier(nn.Module):
    """Per-match inlier probability and the translation of the inliers (module docstring)."""

    def __init__(self, hidden_dim: int, range_scale_m: float) -> None:
        """range_scale_m: the range that scales the keypoint range feature to ~[0, 1] [m]."""
        super().__init__()
        if not range_scale_m > 0:
            raise ValueError(f"InlierClassifier: range_scale_m must be > 0, got {range_scale_m}")
        self.range_scale_m = float(range_scale_m)
        self.mlp = nn.Sequential(nn.Linear(N_MATCH_FEATURES, hidden_dim), nn.LeakyReLU(0.1),
                                 nn.Linear(hidden_dim, 1))
        nn.init.zeros_(self.mlp[-1].weight)
        nn.init.zeros_(self.mlp[-1].bias)

    def forward(self, keypoints_m: torch.Tensor, pseudo_m: torch.Tensor, evidence, yaw: torch.Tensor,
                yaw_svd: torch.Tensor) -> InlierFit:
        """Args: keypoints_m, pseudo_m ``(..., N, 2)``; evidence: a
        :class:`network.radar_encoder.MatchEvidence` of ``(..., N)`` fields; yaw ``(...)`` the
        prior rotation [rad]; yaw_svd ``(...)`` the radar's own SVD yaw (its disagreement with
        the prior is a quality number). Runs in float32 under a bf16 autocast."""
        with torch.autocast(device_type=keypoints_m.device.type, enabled=False):
            return self._fit(*(at_least_fp32(x) for x in (keypoints_m, pseudo_m)), evidence,
                             *(at_least_fp32(x) for x in (yaw, yaw_svd)))

    def _fit(self, keypoints_m, pseudo_m, evidence, yaw, yaw_svd) -> InlierFit:
        evidence = type(evidence)(*(at_least_fp32(x) for x in evidence.fields()))
        mask = evidence.in_range
        votes = translation_votes(keypoints_m, pseudo_m, yaw)
        mode, density = consensus_mode(votes.detach(), mask)
        dist = (votes - mode[..., None, :]).norm(dim=-1)  # (..., N) [m]
        range_m = keypoints_m.norm(dim=-1)
        features = torch.stack([
            torch.log1p(dist), density, evidence.kp_score, evidence.pseudo_score, evidence.similarity,
            torch.log1p(evidence.spread_m), range_m / self.range_scale_m,
        ], dim=-1)
        prior_logit = 2.0 - 0.5 * (dist / VOTE_SIGMA_M) ** 2
        logits = prior_logit + self.mlp(features)[..., 0]
        prob = torch.sigmoid(logits) * mask
        total = prob.sum(-1, keepdim=True)
        w = prob / total.clamp_min(_EPS)
        translation = (w[..., None] * votes).sum(-2)
        residual2 = ((votes - translation[..., None, :]) ** 2).sum(-1)
        yaw_gap = torch.remainder(yaw_svd - yaw + torch.pi, 2 * torch.pi) - torch.pi
        quality = torch.stack([
            total[..., 0] / mask.sum(-1).clamp_min(1.0),
            torch.sqrt((w * residual2).sum(-1) + _EPS),
            (w * density).sum(-1),
            (w * evidence.spread_m).sum(-1),
            torch.rad2deg(yaw_gap.abs()).clamp(max=10.0),
        ], dim=-1)
        return InlierFit(logits=logits, prob=prob, translation=translation, quality=quality)


def inlier_loss(logits: torch.Tensor, labels: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy of the inlier logits, the mean over the valid matches (0 if none).

    Unweighted, so that the probabilities stay calibrated: the fit weights each match by its
    posterior odds of being right."""
    bce = nn.functional.binary_cross_entropy_with_logits(logits, labels, reduction="none")
    return (bce * valid).sum() / valid.sum().clamp_min(1.0)
