"""Geometric pose prior of a frame: the integrated gyro's rotation (and, with the radar, the
translation of the matches at that rotation, ``network.inliers``).

A MEMS gyro integrated over one 0.25 s radar frame is accurate to ~0.01° in yaw, one to two
orders of magnitude better than a rotation regressed from images; the pose head therefore
predicts a residual on top of it (``network.heads.PoseHead`` in residual mode).

Frames: the IMU samples are in the body (IMU/Applanix) frame ``b``; the pose of the network is
in the pose frame ``p`` (``DataConfig.pose_frame``: the radar by default). With the rotation
``R_pose_body`` of the calibration, the relative rotation of frame k is
``R_pk_pk1 = R_pose_body @ R_bk_bk1 @ R_pose_body^T`` (the lever arm does not change a rotation).
"""
from __future__ import annotations

import torch

from network.shapes import check_shape

_SMALL_ANGLE = 1e-6  # below this |phi| [rad] the exponential uses its Taylor series


def so3_exp(phi: torch.Tensor) -> torch.Tensor:
    """Rodrigues: rotation vectors ``(..., 3)`` [rad] -> rotation matrices ``(..., 3, 3)``."""
    check_shape("phi", phi, (None,) * (phi.dim() - 1) + (3,), "(..., 3)")
    theta2 = (phi * phi).sum(-1, keepdim=True)[..., None]  # (..., 1, 1)
    theta = theta2.clamp_min(_SMALL_ANGLE ** 2).sqrt()
    small = theta2 < _SMALL_ANGLE ** 2
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(theta)) / theta.pow(2))
    x, y, z = phi.unbind(-1)
    zero = torch.zeros_like(x)
    skew = torch.stack([
        torch.stack([zero, -z, y], -1),
        torch.stack([z, zero, -x], -1),
        torch.stack([-y, x, zero], -1),
    ], -2)
    eye = torch.eye(3, dtype=phi.dtype, device=phi.device).expand(skew.shape)
    return eye + a * skew + b * (skew @ skew)


def integrate_gyro(omega_b: torch.Tensor, dt_s: torch.Tensor) -> torch.Tensor:
    """Rotation of the body between the first and the last sample of each frame.

    The ``S`` samples are uniformly spaced over the frame, both ends included (as
    ``hybrid.data.imu.resample_imu`` writes them), so they span ``S - 1`` steps of
    ``dt_s / (S - 1)``; each step rotates by the mean rate of its two ends (trapezoid), and the
    steps compose on the right: ``R_bk_bk1 = Π_i exp(½(ω_i + ω_{i+1}) h)``. Computed in float64.

    Args:
        omega_b: ``(B, W, S, 3)`` angular rate in the body frame [rad/s], S >= 2.
        dt_s: ``(B, W)`` frame durations [s].
    Returns:
        ``(B, W, 3, 3)`` ``R_bk_bk1`` (in the dtype of ``omega_b``).
    """
    check_shape("omega_b", omega_b, (None, None, None, 3), "(B, W, S, 3)")
    batch, n_frames, n_samples, _ = omega_b.shape
    check_shape("dt_s", dt_s, (batch, n_frames), "(B, W)")
    if n_samples < 2:
        raise ValueError(f"integrate_gyro: need >= 2 samples per frame, got {n_samples}")
    w = omega_b.double()
    h = (dt_s.double() / (n_samples - 1))[..., None, None]  # (B, W, 1, 1)
    steps = so3_exp(0.5 * (w[:, :, 1:] + w[:, :, :-1]) * h)  # (B, W, S-1, 3, 3)
    rot = steps[:, :, 0]
    for i in range(1, n_samples - 1):
        rot = rot @ steps[:, :, i]
    return rot.to(omega_b.dtype)


def rotation_to_rpy(rot: torch.Tensor) -> torch.Tensor:
    """``R = Rz(yaw) Ry(pitch) Rx(roll)`` ``(..., 3, 3)`` -> ``[roll, pitch, yaw]`` ``(..., 3)`` [rad]."""
    check_shape("rot", rot, (None,) * (rot.dim() - 2) + (3, 3), "(..., 3, 3)")
    roll = torch.atan2(rot[..., 2, 1], rot[..., 2, 2])
    pitch = torch.asin((-rot[..., 2, 0]).clamp(-1.0, 1.0))
    yaw = torch.atan2(rot[..., 1, 0], rot[..., 0, 0])
    return torch.stack([roll, pitch, yaw], dim=-1)


def gyro_rotation_prior(imu: torch.Tensor, dt_s: torch.Tensor, R_pose_body: torch.Tensor) -> torch.Tensor:
    """``[roll, pitch, yaw]`` of ``R_pk_pk1`` from the gyro channels of the network's IMU input.

    Args:
        imu: ``(B, W, S, 6)`` ``[acc_b, omega_b]``.
        dt_s: ``(B, W)`` frame durations [s].
        R_pose_body: ``(3, 3)`` or ``(B, 3, 3)`` rotation of the body frame in the pose frame.
    Returns:
        ``(B, W, 3)`` [rad].
    """
    check_shape("imu", imu, (None, None, None, 6), "(B, W, S, 6)")
    R_b = integrate_gyro(imu[..., 3:], dt_s)
    R_pb = R_pose_body.to(R_b.dtype)
    if R_pb.dim() == 2:
        check_shape("R_pose_body", R_pb, (3, 3), "(3, 3)")
        R_pb = R_pb.expand(imu.shape[0], 3, 3)
    else:
        check_shape("R_pose_body", R_pb, (imu.shape[0], 3, 3), "(B, 3, 3)")
    R_pb = R_pb[:, None]  # (B, 1, 3, 3)
    return rotation_to_rpy(R_pb @ R_b @ R_pb.transpose(-1, -2))


def frame_dt_from_stamps(t_us: torch.Tensor) -> torch.Tensor:
    """``(B, W+1)`` radar stamps [us] -> ``(B, W)`` frame durations [s]."""
    check_shape("t_us", t_us, (None, None), "(B, W+1)")
    return (t_us[:, 1:] - t_us[:, :-1]).double().mul(1e-6).float()
