"""The radar's own yaw (``network.radar_rotation``): known rotations of a rendered, shifted scene
are recovered whatever the reference, with the project's sign; the sigma separates structure
from noise; shapes are checked. (The grid's pull towards the reference that the passes undo is a
property of real polar -> cartesian images, a few % on these analytic renderings: it is measured
by ``benchmarks/radar_rotation_quality.py``, not here.)"""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from network.radar_rotation import RadarYaw, radar_yaw, spectral_rotation, yaw_sigma

PX, RES, MAX_RANGE_M = 256, 0.5, 64.0


def _render(points_m: np.ndarray, power: np.ndarray, sigma_m: float = 0.6) -> torch.Tensor:
    """Gaussian blobs at radar-frame points ``(N, 2)`` [x forward, y right], evaluated exactly at
    each pixel centre (no interpolation: the rotation is in the scene, not in the image)."""
    centre = PX / 2.0 - 0.5
    idx = np.arange(PX)
    x = (centre - idx)[:, None] * RES
    y = (idx - centre)[None, :] * RES
    img = np.zeros((PX, PX))
    for (px_m, py_m), p in zip(points_m, power):
        img += p * np.exp(-((x - px_m) ** 2 + (y - py_m) ** 2) / (2 * sigma_m ** 2))
    return torch.from_numpy(np.clip(img, 0, 1)).float()


def _pair(t: tuple[float, float], yaw: float, seed: int = 0, n: int = 250) -> tuple[torch.Tensor, torch.Tensor]:
    """Scans k and k+1 of a static scene for ``T_k_k1`` = (t, yaw): ``p_k = R p_k1 + t``."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(5.0, 62.0, n)
    a = rng.uniform(-math.pi, math.pi, n)
    pts_k, power = np.stack([r * np.cos(a), r * np.sin(a)], 1), rng.uniform(0.3, 1.0, n)
    c, s = math.cos(yaw), math.sin(yaw)
    pts_k1 = (pts_k - np.asarray(t)) @ np.array([[c, -s], [s, c]])  # rows: R^T (p_k - t)
    return _render(pts_k, power), _render(pts_k1, power)


@pytest.mark.parametrize("t,yaw_deg,ref_deg", [((2.0, 0.1), 0.6, 0.6), ((2.3, -0.4), 0.6, 0.8),
                                               ((1.2, 0.5), -1.5, -1.3), ((3.1, 0.0), 0.3, 0.0)])
def test_known_yaw_of_a_shifted_scene_is_recovered(t, yaw_deg, ref_deg):
    # a reference up to 0.3 deg off (a bad gyro frame) still gives the scene's yaw
    a, b = _pair(t, math.radians(yaw_deg))
    fit = radar_yaw(a, b, torch.tensor(math.radians(ref_deg)), RES, MAX_RANGE_M, min_range_m=5.0)
    assert isinstance(fit, RadarYaw)
    assert abs(math.degrees(fit.yaw.item()) - yaw_deg) < 0.05


def test_sign_convention_from_zero():
    # positive yaw about z down turns x (forward) towards y (right): p_k = R p_k1 + t
    for yaw_deg in (1.0, -1.0):
        a, b = _pair((2.0, 0.0), math.radians(yaw_deg), seed=3)
        fit = radar_yaw(a, b, torch.tensor(0.0), RES, MAX_RANGE_M, min_range_m=5.0, passes=6)
        assert math.copysign(1.0, fit.yaw.item()) == math.copysign(1.0, yaw_deg)
        assert abs(math.degrees(fit.yaw.item()) - yaw_deg) < 0.05


def test_the_answer_does_not_depend_on_the_reference():
    # what lets the graph estimate the gyro bias: a reference 1 deg either side changes nothing
    a, b = _pair((2.0, 0.3), math.radians(0.4), seed=5)
    out = [math.degrees(radar_yaw(a, b, torch.tensor(math.radians(ref)), RES, MAX_RANGE_M,
                                  min_range_m=5.0).yaw.item()) for ref in (-0.6, 0.4, 1.4)]
    assert max(out) - min(out) < 0.02
    np.testing.assert_allclose(out, 0.4, atol=0.02)


def test_batched_shapes_and_sigma_separates_structure_from_noise():
    a, b = _pair((2.5, 0.0), math.radians(0.5), seed=1)
    g = torch.Generator().manual_seed(0)
    noise_a, noise_b = torch.rand(PX, PX, generator=g), torch.rand(PX, PX, generator=g)
    k = torch.stack([torch.stack([a, noise_a, a])])  # (1, 3, P, P)
    k1 = torch.stack([torch.stack([b, noise_b, b])])
    ref = torch.full((1, 3), math.radians(0.5))
    fit = radar_yaw(k, k1, ref, RES, MAX_RANGE_M, min_range_m=5.0)
    assert fit.yaw.shape == fit.sigma.shape == fit.sharpness.shape == (1, 3)
    assert fit.yaw[0, 0].item() == pytest.approx(fit.yaw[0, 2].item(), abs=1e-6)  # frames are independent
    assert fit.sigma[0, 1] > 2.0 * fit.sigma[0, 0]
    assert (fit.sigma > 0).all()


def test_sigma_is_monotone_in_sharpness_and_pixel_and_floored():
    s = yaw_sigma(torch.tensor([0.2, 0.5, 0.9, 1.0]), RES)
    assert (s[:-1] >= s[1:]).all() and s[-1] > 0
    assert yaw_sigma(torch.tensor(0.5), 0.25) < yaw_sigma(torch.tensor(0.5), 0.5)  # finer pixels


def test_wrong_shapes_and_passes_are_refused():
    a, b = _pair((2.0, 0.0), 0.0)
    with pytest.raises(ValueError, match="yaw_ref"):
        radar_yaw(a, b, torch.zeros(2), RES, MAX_RANGE_M)
    with pytest.raises(ValueError, match="scan_k1"):
        radar_yaw(a, b[:-1], torch.tensor(0.0), RES, MAX_RANGE_M)
    with pytest.raises(ValueError, match="passes"):
        radar_yaw(a, b, torch.tensor(0.0), RES, MAX_RANGE_M, passes=0)


def test_scan_k1_drawn_turned_gives_the_same_yaw():
    # draw_k1: scan k+1 drawn turned by each pass's yaw, as the deskewed polar rendering does
    rng = np.random.default_rng(7)
    r, a = rng.uniform(5.0, 62.0, 250), rng.uniform(-math.pi, math.pi, 250)
    pts_k, power = np.stack([r * np.cos(a), r * np.sin(a)], 1), rng.uniform(0.3, 1.0, 250)
    t, yaw = np.array([2.0, 0.2]), math.radians(0.7)

    def R(th: float) -> np.ndarray:
        return np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])

    def draw(turn: float) -> torch.Tensor:  # J(p) = I_k1(R(turn)^T p): blobs at R(turn) p_k1
        return _render((pts_k - t) @ R(yaw) @ R(turn).T, power)

    scan_k = _render(pts_k, power)
    fit = radar_yaw(scan_k, None, torch.tensor(0.0), RES, MAX_RANGE_M, min_range_m=5.0, passes=6, draw_k1=draw)
    assert abs(math.degrees(fit.yaw.item()) - 0.7) < 0.05
    with pytest.raises(ValueError, match="scan_k1 or draw_k1"):
        radar_yaw(scan_k, scan_k, torch.tensor(0.0), RES, MAX_RANGE_M, draw_k1=draw)
