"""Pose prior: gyro integration against known rotations, residual head zero-init, the prior
model's outputs and gradients."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from network.config import ModelConfig
from network.prior import frame_dt_from_stamps, gyro_rotation_prior, integrate_gyro, rotation_to_rpy, so3_exp
from network.raci_net import RaciNet

TINY = dict(
    radar_px=64, radar_res_m=1.0, radar_patch_px=16, radar_unet_channels=(4, 8),
    radar_match_stride=2, radar_match_chunk=0, radar_desc_proj_channels=2, radar_feature_dim=8,
    camera_height=32, camera_width=40, camera_encoder_channels=(4, 8, 8), camera_fmap_dim=8,
    camera_hidden_dim=8, camera_context_dim=4, camera_motion_dim=8, camera_corr_levels=2,
    camera_corr_radius=1, camera_iters=2, camera_pool_hw=(2, 2), camera_feature_dim=8,
    imu_samples=8, imu_hidden_dim=8, attention_hidden_dim=8, temporal_hidden_dim=16,
    pose_head_hidden_dim=16, covariance_head_hidden_dim=8,
)


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def test_so3_exp_matches_axis_angle_and_small_angles():
    phi = torch.tensor([[0.0, 0.0, 0.7], [0.3, 0.0, 0.0], [1e-9, 0.0, 0.0]], dtype=torch.float64)
    R = so3_exp(phi).numpy()
    np.testing.assert_allclose(R[0], _rz(0.7), atol=1e-12)
    np.testing.assert_allclose(R[1], _rx(0.3), atol=1e-12)
    np.testing.assert_allclose(R[2], np.eye(3), atol=1e-9)


def test_constant_rate_integrates_to_the_exact_rotation():
    # 0.4 rad/s about z for 0.25 s: exactly Rz(0.1), whatever the number of samples
    omega = torch.zeros(1, 2, 12, 3)
    omega[0, 0, :, 2] = 0.4
    omega[0, 1, :, 0] = -0.8  # about x
    dt = torch.tensor([[0.25, 0.25]])
    R = integrate_gyro(omega, dt).double().numpy()
    np.testing.assert_allclose(R[0, 0], _rz(0.1), atol=1e-6)
    np.testing.assert_allclose(R[0, 1], _rx(-0.2), atol=1e-6)


def test_linearly_growing_rate_is_integrated_exactly_by_the_trapezoid():
    # omega_z(t) = a t about a fixed axis: angle = a T^2 / 2 (trapezoid exact for linear rates)
    a, T, S = 2.0, 0.3, 9
    t = torch.linspace(0.0, T, S, dtype=torch.float64)
    omega = torch.zeros(1, 1, S, 3, dtype=torch.float64)
    omega[0, 0, :, 2] = a * t
    R = integrate_gyro(omega, torch.tensor([[T]], dtype=torch.float64)).numpy()[0, 0]
    np.testing.assert_allclose(R, _rz(a * T * T / 2), atol=1e-12)


def test_rotation_to_rpy_inverts_rz_ry_rx():
    rpy = torch.tensor([[0.05, -0.2, 2.9], [-0.4, 0.3, -1.0]], dtype=torch.float64)
    r, p, y = rpy.unbind(-1)
    R = (so3_exp(torch.stack([0 * y, 0 * y, y], -1)) @ so3_exp(torch.stack([0 * p, p, 0 * p], -1))
         @ so3_exp(torch.stack([r, 0 * r, 0 * r], -1)))
    torch.testing.assert_close(rotation_to_rpy(R), rpy, atol=1e-12, rtol=0)


def test_prior_is_expressed_in_the_pose_frame():
    # body yaw rate +0.4 rad/s; the pose frame is the body turned upside down about x
    # (z down, as the radar's): there the same rotation is a yaw of -0.1 rad
    imu = torch.zeros(1, 1, 8, 6)
    imu[..., 5] = 0.4
    R_pose_body = torch.from_numpy(_rx(math.pi)).float()
    rpy = gyro_rotation_prior(imu, torch.tensor([[0.25]]), R_pose_body)
    torch.testing.assert_close(rpy[0, 0], torch.tensor([0.0, 0.0, -0.1]), atol=1e-6, rtol=0)


def test_frame_dt_from_stamps():
    t_us = torch.tensor([[1_000_000, 1_250_000, 1_499_000]])
    torch.testing.assert_close(frame_dt_from_stamps(t_us), torch.tensor([[0.25, 0.249]]))


def _inputs(batch=2, n_frames=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    radar = torch.rand(batch, n_frames + 1, 1, 64, 64, generator=g)
    camera = torch.rand(batch, n_frames + 1, 3, 32, 40, generator=g)
    imu = torch.randn(batch, n_frames, 8, 6, generator=g) * 0.3
    return radar, camera, imu


@pytest.mark.parametrize("prior", ["imu", "imu_radar"])
def test_untrained_residual_head_returns_the_prior_exactly(prior):
    torch.manual_seed(0)
    net = RaciNet(ModelConfig(**TINY, pose_prior=prior))
    R_pose_body = torch.from_numpy(_rx(math.pi)).float()
    net.set_pose_frame_rotation(R_pose_body)
    radar, camera, imu = _inputs()
    dt = torch.full((2, 3), 0.25)
    out = net(radar, camera, imu, frame_dt_s=dt)
    assert out.prior_pose is not None
    torch.testing.assert_close(out.pose, out.prior_pose, atol=0, rtol=0)
    torch.testing.assert_close(out.pose[..., 3:], gyro_rotation_prior(imu, dt, R_pose_body), atol=1e-6, rtol=0)
    if prior == "imu":
        torch.testing.assert_close(out.pose[..., :3], net.pose_head.pose_mean[:3].expand(2, 3, 3))
    else:
        assert out.radar_inlier_logits.shape == (2, 3, 16)
        assert out.prior_quality.shape == (2, 3, 5) and torch.isfinite(out.prior_quality).all()
    # gradients reach the residual head's last layer and the encoders
    (out.pose.square().sum() + out.log_var.sum()).backward()
    assert net.pose_head.mlp[-1].weight.grad.abs().sum() > 0
    assert net.imu_encoder.lstm.weight_ih_l0.grad.abs().sum() > 0
    if prior == "imu_radar":
        assert net.radar_inliers.mlp[-1].weight.grad.abs().sum() > 0


def test_prior_model_needs_frame_durations():
    net = RaciNet(ModelConfig(**TINY, pose_prior="imu"))
    radar, camera, imu = _inputs()
    with pytest.raises(ValueError, match="frame_dt_s"):
        net(radar, camera, imu)


def test_prior_config_errors():
    with pytest.raises(ValueError, match="needs use_imu"):
        ModelConfig(**{**TINY, "use_imu": False}, pose_prior="imu")
    with pytest.raises(ValueError, match="pose_prior"):
        ModelConfig(**TINY, pose_prior="gps")
    with pytest.raises(ValueError, match="radar_max_range_m"):
        ModelConfig(**TINY, radar_max_range_m=-1.0)


def test_no_prior_model_keeps_the_paper_state_dict_keys():
    keys = set(RaciNet(ModelConfig(**TINY)).state_dict())
    assert "R_pose_body" not in keys and not any(k.startswith("radar_inliers") for k in keys)


@pytest.mark.parametrize("translation", ["votes", "correlation"])
def test_streaming_step_equals_window_with_prior(translation):
    torch.manual_seed(1)
    net = RaciNet(ModelConfig(**TINY, pose_prior="imu_radar", radar_prior_translation=translation,
                              radar_max_range_m=30.0)).eval()
    for p in net.pose_head.mlp[-1].parameters():  # a trained-looking residual
        torch.nn.init.normal_(p, std=0.1)
    radar, camera, imu = _inputs(batch=1, n_frames=2)
    dt = torch.tensor([[0.25, 0.26]])
    with torch.no_grad():
        full = net(radar, camera, imu, frame_dt_s=dt)
        s0 = net.step(radar[:, :2], camera[:, :2], imu[:, 0], frame_dt_s=dt[:, 0])
        s1 = net.step(radar[:, 1:], camera[:, 1:], imu[:, 1], state=s0.state, cache=s0.cache, frame_dt_s=dt[:, 1])
    torch.testing.assert_close(torch.cat([s0.pose, s1.pose], 1), full.pose, atol=1e-5, rtol=1e-4)


def test_rotation_stays_the_gyro_when_the_head_refines_only_the_translation():
    torch.manual_seed(0)
    net = RaciNet(ModelConfig(**TINY, pose_prior="imu", pose_prior_refine_rotation=False))
    torch.nn.init.normal_(net.pose_head.mlp[-1].weight, std=0.5)  # a trained-looking residual
    radar, camera, imu = _inputs()
    out = net(radar, camera, imu, frame_dt_s=torch.full((2, 3), 0.25))
    torch.testing.assert_close(out.pose[..., 3:], out.prior_pose[..., 3:], atol=0, rtol=0)
    assert (out.pose[..., :3] - out.prior_pose[..., :3]).abs().max() > 1e-3
