"""Deskewed polar -> cartesian (``polar_to_cartesian_deskewed``): at rest it is the plain image;
in motion, posts swept by a moving radar land where they are at the scan's time."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hybrid.constants import RADAR_ENCODER_SIZE, RADAR_RANGE_OFFSET_M
from hybrid.data.radar import RadarScan, polar_to_cartesian, polar_to_cartesian_deskewed
from hybrid.errors import DataError

A, BINS, BIN_M = 400, 240, 0.2  # azimuths per turn, range bins, bin size: 48 m of range
PERIOD_US = 625  # 4 Hz: 250 ms per turn
PX, RES = 320, 0.25


def _moving_scan(posts_m: np.ndarray, v_mps: tuple[float, float], w_radps: float) -> RadarScan:
    """A scan of point posts ``(N, 2)`` given at the scan's time, swept by a radar moving at ``v``
    and turning at ``w`` (radar frame: x forward, y right, yaw about z down)."""
    t_us = np.arange(A, dtype=np.int64) * PERIOD_US
    encoder = (np.arange(A) * (RADAR_ENCODER_SIZE // A)).astype(np.uint16)
    t_ref = t_us[A // 2 - 1]
    dt = (t_us - t_ref)[:, None] * 1e-6  # (A, 1)
    c, s = np.cos(w_radps * dt), np.sin(w_radps * dt)
    dx = posts_m[None, :, 0] - v_mps[0] * dt
    dy = posts_m[None, :, 1] - v_mps[1] * dt
    x, y = c * dx + s * dy, -s * dx + c * dy  # (A, N): R(-w dt) (p - v dt), each azimuth's view
    beam = np.arange(A)[:, None] * (2 * math.pi / A)
    off = np.abs(np.angle(np.exp(1j * (np.arctan2(y, x) - beam))))
    power = np.zeros((A, BINS), np.uint8)
    for j, i in enumerate(off.argmin(axis=0)):  # each post is seen by the azimuth nearest to it
        b = int(round((math.hypot(x[i, j], y[i, j]) - RADAR_RANGE_OFFSET_M) / BIN_M))
        power[i, b - 1:b + 2] = 255
    return RadarScan.from_azimuths(t_us, encoder, power, BIN_M)


def _centroid(img: np.ndarray, p_m: np.ndarray, half_m: float = 3.0) -> np.ndarray:
    centre = PX / 2.0 - 0.5
    idx = np.arange(PX)
    x = np.broadcast_to((centre - idx)[:, None] * RES, img.shape)
    y = np.broadcast_to((idx - centre)[None, :] * RES, img.shape)
    w = img * ((np.abs(x - p_m[0]) < half_m) & (np.abs(y - p_m[1]) < half_m))
    return np.array([(w * x).sum(), (w * y).sum()]) / w.sum()


POSTS = np.array([[25 * math.cos(a), 25 * math.sin(a)] for a in np.radians([20, 100, 180, 260, 340])])


def test_at_rest_it_is_the_plain_image():
    scan = _moving_scan(POSTS, (0.0, 0.0), 0.0)
    plain = polar_to_cartesian(scan, PX, RES)
    deskewed = polar_to_cartesian_deskewed(scan, PX, RES, (0.0, 0.0), 0.0)
    assert deskewed.shape == plain.shape and deskewed.dtype == np.float32
    np.testing.assert_allclose(deskewed, plain, atol=0.05)


@pytest.mark.parametrize("v,w", [((10.0, 0.0), 0.0), ((8.0, 0.5), 0.4)])
def test_moving_posts_land_where_they_are_at_the_scan_time(v, w):
    scan = _moving_scan(POSTS, v, w)
    plain = polar_to_cartesian(scan, PX, RES)
    deskewed = polar_to_cartesian_deskewed(scan, PX, RES, v, w)
    err_plain = [np.linalg.norm(_centroid(plain, p) - p) for p in POSTS]
    err_deskewed = [np.linalg.norm(_centroid(deskewed, p) - p) for p in POSTS]
    assert np.isfinite(err_plain + err_deskewed).all()
    # a post snaps to its nearest azimuth (0.9 deg: 0.39 m at 25 m), so within one pixel
    assert max(err_deskewed) < RES
    # posts swept ~110 ms before or after the scan's time are ~1 m off in the plain image
    assert err_plain[0] > 0.7 and err_plain[-1] > 0.7


def test_bad_image_size_is_refused():
    scan = _moving_scan(POSTS, (0.0, 0.0), 0.0)
    with pytest.raises(DataError, match="cart_px"):
        polar_to_cartesian_deskewed(scan, 0, RES, (0.0, 0.0), 0.0)


def test_drawn_turned_is_the_image_turned_as_rotate_image_turns_it():
    import torch

    from network.radar_correlation import rotate_image

    scan = _moving_scan(POSTS, (6.0, 0.0), 0.2)
    turn = math.radians(12.0)
    drawn = polar_to_cartesian_deskewed(scan, PX, RES, (6.0, 0.0), 0.2, output_yaw_rad=turn)
    turned = rotate_image(torch.from_numpy(polar_to_cartesian_deskewed(scan, PX, RES, (6.0, 0.0), 0.2))[None],
                          torch.tensor([turn]))[0].numpy()
    c, s = math.cos(turn), math.sin(turn)
    for p in POSTS:  # each post lands at R(turn) p in both, within a pixel
        q = np.array([c * p[0] - s * p[1], s * p[0] + c * p[1]])
        assert np.linalg.norm(_centroid(drawn, q) - q) < RES
        assert np.linalg.norm(_centroid(turned, q) - q) < RES
