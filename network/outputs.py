"""What RaCI-Net hands back (:class:`RaciNetOutput`), what it carries from one call to the next
(:class:`StreamCache`), and its encoders' per-frame outputs (:class:`FrameFeatures`, the input
of fusion, temporal model and heads)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from network.radar_correlation import CorrelationFit
from network.radar_encoder import RadarFrames
from network.temporal import TemporalState


@dataclass
class StreamCache:
    """Encodings of the last scan and image of a window, with the validity they were made with.

    Streaming passes a window's cache to the next call whose first scan and image are those same
    ones (the caller guarantees that); each scan then goes through the radar encoder and each image
    through the camera feature encoder once instead of twice. An entry whose validity differs
    from the new call's first flag is not used.
    """

    radar: Any  # the radar encoder's own encoding of the last scan (RadarFrames.last_scan)
    radar_valid: torch.Tensor | None  # (B,) bool
    camera_fmap: torch.Tensor | None  # (B, D, H/8, W/8)
    camera_valid: torch.Tensor | None  # (B,) bool


@dataclass
class FrameFeatures:
    """Per-frame encoder outputs of a window."""

    features: dict[str, torch.Tensor]  # "imu" / "radar" / "camera" -> (B, W, D_m)
    flags: torch.Tensor  # (B, W, 2) float [camera_valid, radar_valid] of each frame
    radar: RadarFrames | None
    camera_flow: torch.Tensor | None  # (B, W, 2, H/8, W/8)
    cache: StreamCache
    # model.radar_prior_translation=correlation: the scans' shift at the gyro's yaw (B, W, ...)
    radar_correlation: CorrelationFit | None = None


@dataclass
class RaciNetOutput:
    """Network outputs; component order ``[x, y, z, roll, pitch, yaw]`` (m, rad), in the frame of
    the training targets (``DataConfig.pose_frame``).

    pose ``(B, W, 6)``: relative pose ``T_k_k1`` as ``[t, r]``.
    log_var ``(B, W, 6)``: ``log diag(cov)``.
    cov ``(B, W, 6, 6)``: always filled (diagonal from log_var, or full from the Cholesky head).
    masks: fusion masks, ``(B, W, D_m)`` in [0, 1] (empty for concat fusion).
    radar_pose_aux ``(B, W, 3)``: the radar encoder's own pose ``[t_x, t_y, yaw]`` of ``T_k_k1``
        in the radar frame (x forward, y right, yaw about z down) [m, m, rad]; None when the
        radar is disabled or its encoder gives none (``RadarFrames.pose``).
    radar_keypoints_m, radar_pseudo_m ``(B, W, N, 2)``: the keypoints of scan k and their
        pseudo-points in scan k+1, ``[x, y]`` in the radar frame [m] (the encoder's
        correspondences; the correspondence loss supervises them); None when the radar is
        disabled or its encoder gives no matches (``RadarFrames.matches``).
    camera_flow ``(B, W, 2, H/8, W/8)``: the camera encoder's flow from image k to k+1 [1/8-res px]
        (the photometric loss supervises it); None when the camera is disabled.
    prior_pose, radar_inlier_logits, prior_quality: the pose prior the head refined, the inlier
        classifier's logits and the radar fit's quality (``network.prior``, ``network.inliers``).
    state: temporal LSTM state after the last frame (pass it to the next call).
    flags ``(B, W, 2)``: ``[camera_valid, radar_valid]`` per frame as seen by the fusion.
    cache: encodings of the last scan / image (see :class:`StreamCache`).
    """

    pose: torch.Tensor
    log_var: torch.Tensor
    cov: torch.Tensor
    masks: dict[str, torch.Tensor]
    radar_pose_aux: torch.Tensor | None
    state: TemporalState
    flags: torch.Tensor
    cache: StreamCache | None = None
    radar_keypoints_m: torch.Tensor | None = None
    radar_pseudo_m: torch.Tensor | None = None
    camera_flow: torch.Tensor | None = None
    prior_pose: torch.Tensor | None = None  # (B, W, 6) the pose prior (None without one)
    radar_inlier_logits: torch.Tensor | None = None  # (B, W, N) (pose_prior=imu_radar only)
    prior_quality: torch.Tensor | None = None  # (B, W, N_QUALITY) (pose_prior=imu_radar only)
    radar: RadarFrames | None = None  # the radar encoder's output (its auxiliary loss)


def cached_entry(entry, cached_valid: torch.Tensor | None, valid_first: torch.Tensor):
    """The cached entry if it was made with the same validity as the new first scan/image."""
    if entry is None or cached_valid is None or not torch.equal(cached_valid, valid_first):
        return None
    return entry


def frame_valid(valid: torch.Tensor) -> torch.Tensor:
    """``(B, W+1)`` per image -> ``(B, W)`` per frame (both images valid)."""
    return valid[:, :-1] & valid[:, 1:]
