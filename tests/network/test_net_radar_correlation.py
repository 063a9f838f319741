"""Radar correlation prior: known shifts and rotations of rendered scans are recovered to a
fraction of a pixel, its quality separates structure from noise, and the ``correlation`` prior
of the model uses it (forward and the heads stage's cached encodings; streaming: test_net_prior)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from network.config import ModelConfig
from network.radar_correlation import (N_CORRELATION_QUALITY, correlation_translation, ring_window,
                                       rotate_image)
from network.raci_net import RaciNet

from tests.network.test_net_prior import TINY, _inputs

PX, RES = 256, 0.5


def _render(points_m: np.ndarray, power: np.ndarray, px: int = PX, res: float = RES,
            sigma_m: float = 0.6) -> torch.Tensor:
    """Gaussian blobs at radar-frame points ``(N, 2)`` [x forward, y right] on the cartesian grid."""
    centre = px / 2.0 - 0.5
    idx = np.arange(px)
    x = (centre - idx)[:, None] * res
    y = (idx - centre)[None, :] * res
    img = np.zeros((px, px))
    for (px_m, py_m), p in zip(points_m, power):
        img += p * np.exp(-((x - px_m) ** 2 + (y - py_m) ** 2) / (2 * sigma_m ** 2))
    return torch.from_numpy(np.clip(img, 0, 1)).float()


def _scene(seed: int, n: int = 150) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    r = rng.uniform(5.0, 60.0, n)
    a = rng.uniform(-math.pi, math.pi, n)
    return np.stack([r * np.cos(a), r * np.sin(a)], 1), rng.uniform(0.3, 1.0, n)


def _pair(t: tuple[float, float], yaw: float, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Scans k and k+1 of a static scene for the motion ``T_k_k1`` = (t, yaw): ``p_k = R p_k1 + t``."""
    pts_k, power = _scene(seed)
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s], [s, c]])
    pts_k1 = (pts_k - np.asarray(t)) @ R  # rows: R^T (p_k - t)
    return _render(pts_k, power), _render(pts_k1, power)


@pytest.mark.parametrize("t,yaw", [((2.0, 0.0), 0.0), ((2.37, -0.21), 0.0), ((1.13, 0.42), math.radians(3.0)),
                                   ((-0.8, 1.55), math.radians(-7.0)), ((9.3, 0.0), math.radians(1.0))])
def test_known_motion_is_recovered_to_a_fraction_of_a_pixel(t, yaw):
    a, b = _pair(t, yaw)
    fit = correlation_translation(a, b, torch.tensor(yaw), RES, 2.5, 64.0, 12.0)
    assert fit.translation.shape == (2,) and fit.quality.shape == (N_CORRELATION_QUALITY,)
    np.testing.assert_allclose(fit.translation.numpy(), t, atol=0.06)  # 0.12 px


def test_a_wrong_rotation_costs_accuracy():
    # the gyro's yaw is what makes the shift well defined: 3 degrees off moves the answer
    a, b = _pair((2.0, 0.3), math.radians(3.0))
    right = correlation_translation(a, b, torch.tensor(math.radians(3.0)), RES, 2.5, 64.0, 12.0)
    wrong = correlation_translation(a, b, torch.tensor(0.0), RES, 2.5, 64.0, 12.0)
    assert right.quality[0] > wrong.quality[0] + 0.2  # normalised peak height


def test_batched_leading_dims_and_quality_separates_structure_from_noise():
    a, b = _pair((2.5, 0.0), 0.0, seed=1)
    g = torch.Generator().manual_seed(0)
    noise_a, noise_b = torch.rand(PX, PX, generator=g), torch.rand(PX, PX, generator=g)
    k = torch.stack([torch.stack([a, noise_a])])  # (1, 2, P, P)
    k1 = torch.stack([torch.stack([b, noise_b])])
    fit = correlation_translation(k, k1, torch.zeros(1, 2), RES, 2.5, 64.0, 12.0)
    assert fit.translation.shape == (1, 2, 2) and fit.quality.shape == (1, 2, N_CORRELATION_QUALITY)
    np.testing.assert_allclose(fit.translation[0, 0].numpy(), [2.5, 0.0], atol=0.06)
    structure, noise = fit.quality[0, 0], fit.quality[0, 1]
    assert structure[0] > 0.8 and noise[0] < 0.2  # normalised peak
    assert structure[1] > noise[1]  # peak against the best elsewhere


def test_search_is_bounded_by_max_shift():
    a, b = _pair((9.0, 0.0), 0.0)
    fit = correlation_translation(a, b, torch.tensor(0.0), RES, 2.5, 64.0, 4.0)
    assert fit.translation.abs().max() <= 4.0 + RES


def test_rotate_image_turns_a_point_about_the_radar():
    # a blob ahead at 20 m, rotated by +90 deg (x forward to y right), appears to the right
    img = _render(np.array([[20.0, 0.0]]), np.array([1.0]))
    out = rotate_image(img[None], torch.tensor([math.pi / 2]))[0]
    i, j = np.unravel_index(int(out.argmax()), out.shape)
    centre = PX / 2.0 - 0.5
    # J(p) = I(R^T p): the blob at p_k1 = (20, 0) is seen at p = R p_k1 = (0, 20)
    assert abs((centre - i) * RES - 0.0) < 1.0 and abs((j - centre) * RES - 20.0) < 1.0


def test_ring_window_is_zero_outside_the_ranges():
    w = ring_window(64, 1.0, 2.5, 20.0)
    assert w.max() == 1.0 and w.min() == 0.0
    assert w[31, 31] == 0.0 and w[0, 0] == 0.0  # the radar itself and the corner (45 m)


def test_shape_errors_name_the_argument():
    a = torch.zeros(2, 32, 32)
    with pytest.raises(ValueError, match="scan_k1"):
        correlation_translation(a, torch.zeros(2, 32, 31), torch.zeros(2), 1.0, 2.5, 15.0, 5.0)
    with pytest.raises(ValueError, match="yaw"):
        correlation_translation(a, a, torch.zeros(3), 1.0, 2.5, 15.0, 5.0)


def test_config_rejects_unknown_translation_source_and_bad_search():
    with pytest.raises(ValueError, match="radar_prior_translation"):
        ModelConfig(**TINY, pose_prior="imu_radar", radar_prior_translation="icp")
    with pytest.raises(ValueError, match="radar_correlation_max_shift_m"):
        ModelConfig(**TINY, pose_prior="imu_radar", radar_correlation_max_shift_m=0.0)


def _correlation_net(seed: int = 0) -> RaciNet:
    torch.manual_seed(seed)
    return RaciNet(ModelConfig(**TINY, pose_prior="imu_radar", radar_prior_translation="correlation",
                               radar_max_range_m=30.0))


def test_untrained_correlation_prior_takes_the_correlation_translation():
    net = _correlation_net()
    radar, camera, imu = _inputs()
    dt = torch.full((2, 3), 0.25)
    out = net(radar, camera, imu, frame_dt_s=dt)
    yaw = out.prior_pose[..., 5]
    expect = correlation_translation(radar[:, :-1, 0], radar[:, 1:, 0], yaw, 1.0, 2.5, 30.0, 12.0)
    torch.testing.assert_close(out.pose[..., :2], expect.translation, atol=1e-6, rtol=0)
    # the match fit's 5 quality numbers, then the correlation's
    assert out.prior_quality.shape == (2, 3, 5 + N_CORRELATION_QUALITY)
    torch.testing.assert_close(out.prior_quality[..., 5:], expect.quality, atol=1e-6, rtol=0)


def test_invalid_scan_falls_back_to_the_mean_translation():
    net = _correlation_net()
    radar, camera, imu = _inputs(batch=1, n_frames=2)
    valid = torch.tensor([[True, True, False]])
    out = net(radar, camera, imu, radar_valid=valid, frame_dt_s=torch.full((1, 2), 0.25))
    torch.testing.assert_close(out.prior_pose[0, 1, :3], net.pose_head.pose_mean[:3])
    assert (out.prior_quality[0, 1] == 0).all()


def test_cached_encodings_carry_the_correlation():
    from hybrid.train.heads_stage import EncodedWindows, _predict, encode_batch

    net = _correlation_net(2).eval()
    radar, camera, imu = _inputs(batch=2, n_frames=3)
    batch = {"radar": radar, "camera": camera, "imu": imu, "camera_valid": torch.ones(2, 4, dtype=torch.bool),
             "radar_valid": torch.ones(2, 4, dtype=torch.bool), "t_us": torch.tensor([[0, 250000, 500000, 750000]] * 2),
             "R_pose_body": torch.eye(3).expand(2, 3, 3), "target": torch.zeros(2, 3, 6)}
    enc, _ = encode_batch(net, batch)
    both = EncodedWindows.concat([enc.take(slice(0, 1)), enc.take(slice(1, 2))])
    with torch.no_grad():
        cached = _predict(net, both)
        direct = net(radar, camera, imu, frame_dt_s=torch.full((2, 3), 0.25), R_pose_body=torch.eye(3).expand(2, 3, 3))
    torch.testing.assert_close(cached.pose, direct.pose, atol=1e-6, rtol=0)
