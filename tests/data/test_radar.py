"""Tests of hybrid/data/radar.py: PNG codec round trip, malformed files, polar -> cartesian."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from hybrid.constants import RADAR_ENCODER_SIZE, RADAR_META_COLS, RADAR_RANGE_OFFSET_M
from hybrid.data.radar import RadarScan, decode_radar_png, encode_radar_png, polar_to_cartesian
from hybrid.errors import DataError, SyncError

T0_US = 1_630_000_000_000_000


def random_scan(rng: np.random.Generator, num_az: int, bins: int, res: float = 0.0596,
                jitter: bool = True) -> RadarScan:
    """Scan with irregular azimuth stamps/encoders (like the real sensor) and random power."""
    step_us = rng.integers(600, 650, num_az) if jitter else np.full(num_az, 625)
    az_t = T0_US + np.cumsum(step_us)
    encoder = (np.arange(num_az) * RADAR_ENCODER_SIZE // num_az
               + (rng.integers(0, 3, num_az) if jitter else 0)).astype(np.uint16)
    valid = rng.random(num_az) > 0.05
    power = rng.integers(0, 256, (num_az, bins), dtype=np.uint8)
    return RadarScan.from_azimuths(az_t, encoder, power, res, valid)


@pytest.mark.parametrize("num_az,bins", [(400, 3360), (400, 1), (17, 250), (1, 5)])
def test_png_round_trip_is_lossless(tmp_path: Path, num_az: int, bins: int) -> None:
    rng = np.random.default_rng(num_az * 1000 + bins)
    scan = random_scan(rng, num_az, bins)
    path = tmp_path / f"{scan.t_us}.png"
    encode_radar_png(path, scan)
    back = decode_radar_png(path, scan.range_res_m, expected_bins=bins)
    assert back.t_us == scan.t_us == scan.azimuth_t_us[max(num_az // 2 - 1, 0)]
    np.testing.assert_array_equal(back.azimuth_t_us, scan.azimuth_t_us)
    np.testing.assert_array_equal(back.encoder, scan.encoder)
    np.testing.assert_array_equal(back.valid, scan.valid)
    np.testing.assert_array_equal(back.power, scan.power)
    assert back.range_res_m == scan.range_res_m
    assert not list(tmp_path.glob("*.tmp"))  # atomic write left nothing behind


def test_png_byte_layout_matches_boreas(tmp_path: Path) -> None:
    """Columns 0-7 little-endian int64 µs, 8-9 little-endian uint16, 10 = 255, 11.. power."""
    scan = random_scan(np.random.default_rng(1), 4, 3)
    path = tmp_path / "scan.png"
    encode_radar_png(path, scan)
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (4, RADAR_META_COLS + 3)
    stamp0 = int.from_bytes(img[0, :8].tobytes(), "little", signed=True)
    assert stamp0 == scan.azimuth_t_us[0]
    assert int.from_bytes(img[2, 8:10].tobytes(), "little") == scan.encoder[2]
    np.testing.assert_array_equal(img[:, 10] == 255, scan.valid)
    np.testing.assert_array_equal(img[:, 11:], scan.power)


def test_azimuths_and_ranges() -> None:
    scan = RadarScan.from_azimuths(T0_US + np.arange(4), np.array([0, 1400, 2800, 4200]),
                                   np.zeros((4, 3), np.uint8), 0.5)
    np.testing.assert_allclose(scan.azimuths_rad, [0, np.pi / 2, np.pi, 3 * np.pi / 2])
    np.testing.assert_allclose(scan.ranges_m, np.array([0.0, 0.5, 1.0]) + RADAR_RANGE_OFFSET_M)


def _write_raw(path: Path, img: np.ndarray) -> Path:
    assert cv2.imwrite(str(path), img)
    return path


def _good_image(num_az: int = 8, bins: int = 6) -> np.ndarray:
    scan = random_scan(np.random.default_rng(2), num_az, bins, jitter=False)
    img = np.zeros((num_az, RADAR_META_COLS + bins), np.uint8)
    img[:, :8] = scan.azimuth_t_us.astype("<i8").view(np.uint8).reshape(num_az, 8)
    img[:, 8:10] = scan.encoder.astype("<u2").view(np.uint8).reshape(num_az, 2)
    img[:, 10] = 255
    return img


def test_truncated_png_raises(tmp_path: Path) -> None:
    path = tmp_path / "scan.png"
    encode_radar_png(path, random_scan(np.random.default_rng(3), 400, 500))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataError, match=r"scan\.png: corrupt or truncated radar PNG"):
        decode_radar_png(path, 0.0596)


def test_corrupt_bytes_raise(tmp_path: Path) -> None:
    path = tmp_path / "junk.png"
    path.write_bytes(b"not a png at all")
    with pytest.raises(DataError, match=r"junk\.png: corrupt or truncated"):
        decode_radar_png(path, 0.0596)


def test_missing_file_raises(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"nope\.png"):
        decode_radar_png(tmp_path / "nope.png", 0.0596)


def test_colour_png_raises(tmp_path: Path) -> None:
    path = _write_raw(tmp_path / "rgb.png", np.zeros((4, 20, 3), np.uint8))
    with pytest.raises(DataError, match=r"rgb\.png: radar PNG must be 8-bit grayscale"):
        decode_radar_png(path, 0.0596)


def test_too_few_columns_raises(tmp_path: Path) -> None:
    path = _write_raw(tmp_path / "narrow.png", _good_image()[:, :10])
    with pytest.raises(DataError, match=r"narrow\.png: radar PNG has 10 columns, expected at least 11"):
        decode_radar_png(path, 0.0596)


def test_wrong_bin_count_raises(tmp_path: Path) -> None:
    path = _write_raw(tmp_path / "wide.png", _good_image(bins=6))
    with pytest.raises(DataError, match=r"wide\.png: radar PNG has 6 range bins .* expected 3360"):
        decode_radar_png(path, 0.0596, expected_bins=3360)


def test_invalid_flag_raises(tmp_path: Path) -> None:
    img = _good_image()
    img[3, 10] = 7
    path = _write_raw(tmp_path / "flag.png", img)
    with pytest.raises(DataError, match=r"flag\.png: azimuth row 3 has valid flag 7"):
        decode_radar_png(path, 0.0596)


def test_encoder_out_of_range_raises(tmp_path: Path) -> None:
    img = _good_image()
    img[2, 8:10] = np.array([6000], "<u2").view(np.uint8)
    path = _write_raw(tmp_path / "enc.png", img)
    with pytest.raises(DataError, match=r"enc\.png: azimuth row 2 has encoder count 6000"):
        decode_radar_png(path, 0.0596)


def test_non_monotonic_azimuth_stamps_raise(tmp_path: Path) -> None:
    img = _good_image()
    img[5, :8] = img[4, :8]  # duplicate stamp
    path = _write_raw(tmp_path / "stamps.png", img)
    with pytest.raises(SyncError, match=r"stamps\.png: azimuth row 5 stamp .* not after row 4"):
        decode_radar_png(path, 0.0596)


def test_bad_scan_shapes_raise() -> None:
    with pytest.raises(DataError, match=r"RadarScan.encoder: expected \(4,\) uint16"):
        RadarScan(0, np.arange(4, dtype=np.int64), np.zeros(3, np.uint16), np.ones(4, bool),
                  np.zeros((4, 2), np.uint8), 0.1)


# --- polar -> cartesian ---------------------------------------------------------------------

def _pixel_of(x_m: float, y_m: float, px: int, res: float) -> tuple[int, int]:
    """ARCHITECTURE.md: x = (P/2 - 0.5 - i) res, y = (j - P/2 + 0.5) res."""
    return int(round(px / 2 - 0.5 - x_m / res)), int(round(y_m / res + px / 2 - 0.5))


@pytest.mark.parametrize("azimuth_deg", [0.0, 90.0, 200.25, 315.0])
def test_single_bin_lands_at_the_right_pixel(azimuth_deg: float) -> None:
    num_az, bins, res, px, cart_res = 400, 200, 0.25, 101, 0.5
    step = RADAR_ENCODER_SIZE // num_az
    encoder = (np.arange(num_az) * step).astype(np.uint16)
    power = np.zeros((num_az, bins), np.uint8)
    row = int(round(azimuth_deg / 360 * num_az))
    b = 80  # 19.7 m, inside the 25 m half-width
    power[[row - 1, row, (row + 1) % num_az], b - 1:b + 2] = 255  # a 3x3 blob
    scan = RadarScan.from_azimuths(T0_US + 625 * np.arange(num_az), encoder, power, res)
    cart = polar_to_cartesian(scan, px, cart_res)
    assert cart.shape == (px, px) and cart.dtype == np.float32
    assert 0.0 <= cart.min() and cart.max() <= 1.0
    a = scan.azimuths_rad[row]
    r = b * res + RADAR_RANGE_OFFSET_M
    i, j = _pixel_of(r * np.cos(a), r * np.sin(a), px, cart_res)
    peak = np.unravel_index(np.argmax(cart), cart.shape)
    assert abs(peak[0] - i) <= 1 and abs(peak[1] - j) <= 1, (peak, (i, j))
    assert cart[peak] > 0.9


def test_forward_is_up_and_right_is_right() -> None:
    """A return straight ahead is above the centre; one at 90 deg (right) is right of it."""
    num_az, bins, res, px = 4, 40, 0.5, 41
    power = np.zeros((num_az, bins), np.uint8)
    power[0, 15] = 255  # azimuth 0: forward (+x), 7.2 m
    power[1, 10] = 255  # azimuth 90 deg: right (+y), 4.7 m
    scan = RadarScan.from_azimuths(T0_US + np.arange(num_az), np.array([0, 1400, 2800, 4200]),
                                   power, res)
    cart = polar_to_cartesian(scan, px, res)
    c = px // 2
    fwd = cart[:c, c]
    right = cart[c, c + 1:]
    assert fwd.max() > 0.5 and right.max() > 0.5
    assert np.argmax(fwd) == c - round((15 * res + RADAR_RANGE_OFFSET_M) / res)
    assert np.argmax(right) + 1 == round((10 * res + RADAR_RANGE_OFFSET_M) / res)
    assert cart[c:, c].max() == 0.0 and cart[c, :c].max() == 0.0  # nothing behind/left


def test_uses_measured_azimuths_not_uniform_spacing() -> None:
    """Azimuth rows squeezed into the first quadrant: a return of the last row must appear
    near its measured angle (80 deg), not at 270 deg as uniform spacing would put it."""
    num_az, bins, res = 8, 60, 0.5
    encoder = np.round(np.linspace(0, 80, num_az) / 360 * RADAR_ENCODER_SIZE).astype(np.uint16)
    power = np.zeros((num_az, bins), np.uint8)
    power[-1, 40:44] = 255
    scan = RadarScan.from_azimuths(T0_US + np.arange(num_az), encoder, power, res)
    cart = polar_to_cartesian(scan, 81, res)
    i, j = np.unravel_index(np.argmax(cart), cart.shape)
    x, y = (81 / 2 - 0.5 - i) * res, (j - 81 / 2 + 0.5) * res
    assert abs(np.degrees(np.arctan2(y, x)) - 80.0) < 3.0


def test_interpolates_between_neighbouring_azimuths() -> None:
    """Half-way between two azimuths of power 1 and 0 the image reads 0.5."""
    num_az, bins, res = 4, 40, 0.5
    power = np.zeros((num_az, bins), np.uint8)
    power[0, :] = 255
    scan = RadarScan.from_azimuths(T0_US + np.arange(num_az), np.array([0, 1400, 2800, 4200]),
                                   power, res)
    cart = polar_to_cartesian(scan, 61, res, zero_min_range=False)
    i, j = _pixel_of(10 * np.cos(np.pi / 4), 10 * np.sin(np.pi / 4), 61, res)
    x, y = (61 / 2 - 0.5 - i) * res, (j - 61 / 2 + 0.5) * res
    expected = 1.0 - np.arctan2(y, x) / (np.pi / 2)
    assert cart[i, j] == pytest.approx(expected, abs=0.02)
    # wrap-around: between the last azimuth (270 deg, 0) and the first (0 deg, 1)
    i, j = _pixel_of(10 * np.cos(-np.pi / 4), 10 * np.sin(-np.pi / 4), 61, res)
    assert 0.3 < cart[i, j] < 0.7


def test_min_range_zeroed_and_invalid_rows_ignored() -> None:
    num_az, bins, res = 4, 40, 0.5
    power = np.full((num_az, bins), 255, np.uint8)
    valid = np.array([True, False, True, True])
    scan = RadarScan.from_azimuths(T0_US + np.arange(num_az), np.array([0, 1400, 2800, 4200]),
                                   power, res, valid)
    cart = polar_to_cartesian(scan, 41, res)
    c = 20
    assert cart[c, c] == 0.0  # within 2.5 m
    assert cart[c, c + 15] == 0.0  # 90 deg row invalid
    assert cart[c - 15, c] == pytest.approx(1.0)


def test_unsorted_encoder_rows_are_sorted() -> None:
    """A scan starting mid-turn (encoder wraps 5599 -> 0) projects like its sorted twin."""
    rng = np.random.default_rng(5)
    num_az, bins = 16, 30
    enc = (np.arange(num_az) * (RADAR_ENCODER_SIZE // num_az)).astype(np.uint16)
    power = rng.integers(0, 256, (num_az, bins), dtype=np.uint8)
    shift = 5
    ref = RadarScan.from_azimuths(T0_US + np.arange(num_az), enc, power, 0.5)
    rolled = RadarScan.from_azimuths(T0_US + np.arange(num_az), np.roll(enc, shift),
                                     np.roll(power, shift, axis=0), 0.5)
    swapped_enc, swapped_pow = enc.copy(), power.copy()
    swapped_enc[[3, 4]], swapped_pow[[3, 4]] = enc[[4, 3]], power[[4, 3]]
    swapped = RadarScan.from_azimuths(T0_US + np.arange(num_az), swapped_enc, swapped_pow, 0.5)
    a = polar_to_cartesian(ref, 50, 0.5)
    np.testing.assert_allclose(polar_to_cartesian(rolled, 50, 0.5), a, atol=1e-6)
    np.testing.assert_allclose(polar_to_cartesian(swapped, 50, 0.5), a, atol=1e-6)


def test_bad_cartesian_size_raises() -> None:
    scan = random_scan(np.random.default_rng(6), 8, 8)
    with pytest.raises(DataError, match=r"cart_px >= 1 and cart_res_m > 0"):
        polar_to_cartesian(scan, 0, 0.5)


def _reference_cartesian(scan: RadarScan, px: int, res: float) -> np.ndarray:
    """Slow per-pixel reference: the two measured azimuths around each pixel's angle, linear
    in angle between them (wrapping past 2 pi) and linear in range."""
    az = scan.azimuths_rad
    order = np.argsort(az)
    az_s, pow_s = az[order], scan.power[order].astype(np.float64) / 255.0
    pow_s[:, : int(round(2.5 / scan.range_res_m))] = 0.0
    bins = np.arange(scan.num_bins)
    out = np.zeros((px, px))
    for i in range(px):
        for j in range(px):
            x, y = (px / 2 - 0.5 - i) * res, (j - px / 2 + 0.5) * res
            b = (np.hypot(x, y) - RADAR_RANGE_OFFSET_M) / scan.range_res_m
            if b > scan.num_bins - 1:
                continue
            a = np.mod(np.arctan2(y, x), 2 * np.pi)
            k = np.searchsorted(az_s, a, side="right") - 1  # -1: before the first azimuth
            a_lo = az_s[k] if k >= 0 else az_s[-1] - 2 * np.pi
            a_hi = az_s[k + 1] if k + 1 < len(az_s) else az_s[0] + 2 * np.pi
            w = (a - a_lo) / (a_hi - a_lo)
            v_lo = np.interp(b, bins, pow_s[k])
            v_hi = np.interp(b, bins, pow_s[(k + 1) % len(az_s)])
            out[i, j] = (1 - w) * v_lo + w * v_hi
    return out


def test_matches_a_slow_reference_on_irregular_azimuths() -> None:
    rng = np.random.default_rng(11)
    num_az, bins = 24, 40
    gaps = rng.uniform(0.5, 1.5, num_az)
    enc = np.round(np.cumsum(gaps) / gaps.sum() * RADAR_ENCODER_SIZE + 700) % RADAR_ENCODER_SIZE
    power = np.clip(rng.normal(128, 40, (num_az, bins)), 0, 255).astype(np.uint8)
    scan = RadarScan.from_azimuths(T0_US + np.arange(num_az), enc.astype(np.uint16), power, 0.5)
    fast = polar_to_cartesian(scan, 48, 0.45)
    ref = _reference_cartesian(scan, 48, 0.45)
    err = np.abs(fast - ref)
    assert err.max() < 0.03 and err.mean() < 0.003  # cv2.remap works in 1/32-pixel steps
