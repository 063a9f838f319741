"""The radar and camera decoders take a path, encoded bytes or a decoded array alike."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from hybrid.data.camera import read_camera_png, write_camera_png
from hybrid.data.radar import RadarScan, decode_radar_png, encode_radar_png, radar_scan_pixels
from hybrid.errors import DataError


def _scan(num_az=8, bins=5) -> RadarScan:
    rng = np.random.default_rng(3)
    t = 1_600_000_000_000_000 + np.arange(num_az, dtype=np.int64) * 625
    enc = (np.arange(num_az) * (5600 // num_az)).astype(np.uint16)
    valid = np.ones(num_az, bool)
    valid[2] = False
    return RadarScan.from_azimuths(t, enc, rng.integers(0, 256, (num_az, bins), dtype=np.uint8), 0.0596,
                                   valid)


def _same(a: RadarScan, b: RadarScan) -> None:
    assert a.t_us == b.t_us and a.range_res_m == b.range_res_m
    for name in ("azimuth_t_us", "encoder", "valid", "power"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_radar_from_path_bytes_and_pixels(tmp_path: Path):
    scan = _scan()
    path = tmp_path / f"{scan.t_us}.png"
    encode_radar_png(path, scan)
    _same(decode_radar_png(path, 0.0596, 5), scan)
    _same(decode_radar_png(path.read_bytes(), 0.0596, 5), scan)
    pixels = radar_scan_pixels(scan)
    assert pixels.shape == (8, 11 + 5) and pixels.dtype == np.uint8
    np.testing.assert_array_equal(pixels, cv2.imread(str(path), cv2.IMREAD_UNCHANGED))
    _same(decode_radar_png(pixels, 0.0596, 5), scan)


def test_radar_bad_bytes_and_arrays_name_the_source():
    with pytest.raises(DataError, match=r"radar scan bytes: corrupt or truncated"):
        decode_radar_png(b"\x89PNG not really", 0.0596)
    with pytest.raises(DataError, match=r"radar scan array: radar PNG must be 8-bit grayscale"):
        decode_radar_png(np.zeros((4, 20), np.uint16), 0.0596)
    bad = radar_scan_pixels(_scan())
    bad[1, 10] = 7
    with pytest.raises(DataError, match=r"radar scan array: azimuth row 1 has valid flag 7"):
        decode_radar_png(bad, 0.0596)


def test_camera_from_path_bytes_and_array(tmp_path: Path):
    rgb = np.random.default_rng(1).integers(0, 256, (6, 10, 3), dtype=np.uint8)
    path = tmp_path / "1.png"
    write_camera_png(path, rgb)
    np.testing.assert_array_equal(read_camera_png(path, 6, 10), rgb)
    np.testing.assert_array_equal(read_camera_png(path.read_bytes(), 6, 10), rgb)
    np.testing.assert_array_equal(read_camera_png(rgb, 6, 10), rgb)
    assert read_camera_png(rgb, 3, 5).shape == (3, 5, 3)
    with pytest.raises(DataError, match=r"camera image array: camera PNG must be 8-bit RGB"):
        read_camera_png(np.zeros((6, 10), np.uint8), 6, 10)
    with pytest.raises(DataError, match=r"camera image bytes: corrupt"):
        read_camera_png(b"", 6, 10)
