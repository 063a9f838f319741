"""Weighted 2-D Kabsch, radar pixel geometry, the radar SVD loss and the correspondence loss."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from network.kabsch import (
    pixel_to_metres, radar_match_loss, radar_svd_loss, weighted_kabsch_2d, yaw_to_matrix,
)


def _svd_kabsch_reference(src: np.ndarray, tgt: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Textbook weighted SVD solution for one batch element (numpy)."""
    w = w / w.sum()
    cs, ct = (w[:, None] * src).sum(0), (w[:, None] * tgt).sum(0)
    h = ((src - cs) * w[:, None]).T @ (tgt - ct)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, d]) @ u.T
    return rot, ct - rot @ cs


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_recovers_known_rigid_motion_from_exact_correspondences(dtype):
    g = torch.Generator().manual_seed(0)
    src = torch.randn(3, 50, 2, generator=g, dtype=dtype) * 20.0
    yaw = torch.tensor([0.0, 0.3, -2.5], dtype=dtype)
    t = torch.tensor([[1.0, -2.0], [0.5, 0.1], [-3.0, 4.0]], dtype=dtype)
    tgt = (yaw_to_matrix(yaw)[:, None] @ src[..., None])[..., 0] + t[:, None]
    weights = torch.rand(3, 50, generator=g, dtype=dtype) + 0.1
    pose = weighted_kabsch_2d(src, tgt, weights)
    tol = 1e-4 if dtype == torch.float32 else 1e-10
    torch.testing.assert_close(pose[:, :2], t, atol=tol * 100, rtol=0)
    torch.testing.assert_close(pose[:, 2], yaw, atol=tol, rtol=0)


def test_matches_the_svd_solution_on_noisy_points():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(40, 2)) * 10
    tgt = src @ np.array([[0.9, 0.2], [-0.3, 1.1]]).T + rng.normal(size=(40, 2)) + [2.0, -1.0]
    w = rng.uniform(0.1, 1.0, size=40)
    rot_ref, t_ref = _svd_kabsch_reference(src, tgt, w)
    pose = weighted_kabsch_2d(torch.from_numpy(src)[None], torch.from_numpy(tgt)[None], torch.from_numpy(w)[None])[0]
    np.testing.assert_allclose(yaw_to_matrix(pose[2]).numpy(), rot_ref, atol=1e-10)
    np.testing.assert_allclose(pose[:2].numpy(), t_ref, atol=1e-10)


def test_zero_weight_points_are_ignored():
    g = torch.Generator().manual_seed(2)
    src = torch.randn(1, 20, 2, generator=g, dtype=torch.float64)
    tgt = src + torch.tensor([1.0, 2.0], dtype=torch.float64)
    tgt[0, :5] += 100.0  # outliers
    weights = torch.ones(1, 20, dtype=torch.float64)
    weights[0, :5] = 0.0
    pose = weighted_kabsch_2d(src, tgt, weights)[0]
    torch.testing.assert_close(pose, torch.tensor([1.0, 2.0, 0.0], dtype=torch.float64), atol=1e-9, rtol=0)


def test_pixel_to_metres_follows_the_architecture_convention():
    # P = 4, res 0.5: row 0 is forward (+x), column 3 is right (+y); the centre is between pixels
    uv = torch.tensor([[0.0, 0.0], [3.0, 0.0], [1.5, 1.5]])
    xy = pixel_to_metres(uv, radar_px=4, res_m=0.5)
    torch.testing.assert_close(xy, torch.tensor([[0.75, -0.75], [0.75, 0.75], [0.0, 0.0]]))


def test_gradcheck_kabsch_near_identity():
    g = torch.Generator().manual_seed(3)
    src = torch.randn(2, 6, 2, generator=g, dtype=torch.float64)
    tgt = src + 1e-3 * torch.randn(2, 6, 2, generator=g, dtype=torch.float64)
    weights = torch.rand(2, 6, generator=g, dtype=torch.float64) + 0.5
    for x in (src, tgt, weights):
        x.requires_grad_(True)
    assert torch.autograd.gradcheck(weighted_kabsch_2d, (src, tgt, weights))


def test_gradcheck_pixel_geometry_and_rotation():
    uv = torch.tensor([[10.2, 30.7], [16.0, 15.5]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: pixel_to_metres(x, 32, 0.5), (uv,))
    yaw = torch.tensor([0.0, 1e-4, -1e-3], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(yaw_to_matrix, (yaw,))


def test_radar_svd_loss_known_value():
    d = 0.2
    pred = torch.tensor([[1.0, 0.0, 0.0]])
    target = torch.tensor([[0.0, 0.0, d]])
    expected = 0.5 + 10.0 * (2 * (1 - math.cos(d)) + 2 * math.sin(d)) / 4
    assert radar_svd_loss(pred, target).item() == pytest.approx(expected, rel=1e-6)
    assert radar_svd_loss(target, target).item() == pytest.approx(0.0, abs=1e-7)


def test_kabsch_rejects_mismatched_weights():
    with pytest.raises(ValueError, match=r"weights: expected shape \(B, N\) = \(2, 5\), got \(2, 4\)"):
        weighted_kabsch_2d(torch.zeros(2, 5, 2), torch.zeros(2, 5, 2), torch.ones(2, 4))


def test_radar_svd_loss_rejects_wrong_layout():
    with pytest.raises(ValueError, match=r"expected pose_aux and target of shape \(\.\.\., 3\)"):
        radar_svd_loss(torch.zeros(2, 6), torch.zeros(2, 6))


def test_radar_match_loss_known_values():
    """True position in scan k+1 is R^T (p_k - t); Huber per axis (delta 1 m), summed over x, y."""
    keypoints = torch.tensor([[[10.0, 5.0], [10.0, 5.0], [10.0, 5.0]]])  # (1, 3, 2)
    target = torch.tensor([[1.0, 0.0, 0.0]])  # 1 m forward: the point is at (9, 5) in scan k+1
    exact = torch.tensor([[[9.0, 5.0]] * 3])
    assert radar_match_loss(keypoints, exact, target, 64.0).item() == pytest.approx(0.0, abs=1e-7)
    pseudo = torch.tensor([[[9.5, 5.0], [12.0, 5.0], [9.0, 4.0]]])
    # 0.5 m -> 0.5 * 0.5^2 = 0.125; 3 m -> 3 - 0.5 = 2.5; 1 m -> 0.5
    assert radar_match_loss(keypoints, pseudo, target, 64.0).item() == pytest.approx((0.125 + 2.5 + 0.5) / 3)
    # a quarter turn: p_k = R p_k1, so (1, 0) in scan k is (0, -1) in scan k+1
    turn = torch.tensor([[0.0, 0.0, math.pi / 2]])
    loss = radar_match_loss(torch.tensor([[[1.0, 0.0]]]), torch.tensor([[[0.0, -1.0]]]), turn, 64.0)
    assert loss.item() == pytest.approx(0.0, abs=1e-6)


def test_radar_match_loss_ignores_points_that_leave_the_image():
    keypoints = torch.tensor([[[63.0, 0.0], [0.0, 0.0]]])
    target = torch.tensor([[-2.0, 0.0, 0.0]])  # backward 2 m: (63, 0) moves to (65, 0), outside
    pseudo = torch.tensor([[[0.0, 0.0], [2.0, 0.0]]])  # first far off (ignored), second exact
    assert radar_match_loss(keypoints, pseudo, target, 64.0).item() == pytest.approx(0.0, abs=1e-7)
    gone = torch.tensor([[[63.0, 0.0]]])
    assert radar_match_loss(gone, torch.zeros(1, 1, 2), target, 64.0).item() == 0.0


def test_radar_match_loss_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"same shape \(\.\.\., N, 2\), got \(1, 3, 2\) and \(1, 2, 2\)"):
        radar_match_loss(torch.zeros(1, 3, 2), torch.zeros(1, 2, 2), torch.zeros(1, 3), 64.0)
    with pytest.raises(ValueError, match=r"expected target of shape \(1, 3\), got \(1, 6\)"):
        radar_match_loss(torch.zeros(1, 3, 2), torch.zeros(1, 3, 2), torch.zeros(1, 6), 64.0)
    with pytest.raises(ValueError, match="must be > 0"):
        radar_match_loss(torch.zeros(1, 3, 2), torch.zeros(1, 3, 2), torch.zeros(1, 3), 0.0)
