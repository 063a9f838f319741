"""Tests of hybrid/data/camera.py: lossless round trip, RGB order, resizing, bad files."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from hybrid.data.camera import read_camera_png, resize_camera, write_camera_png
from hybrid.errors import DataError


def test_round_trip_is_lossless_rgb(tmp_path: Path) -> None:
    rgb = np.random.default_rng(0).integers(0, 256, (20, 30, 3), dtype=np.uint8)
    path = tmp_path / "1630000000000000.png"
    write_camera_png(path, rgb)
    np.testing.assert_array_equal(read_camera_png(path, 20, 30), rgb)
    assert not list(tmp_path.glob("*.tmp"))


def test_channel_order_is_rgb(tmp_path: Path) -> None:
    """A pure red image written by OpenCV as BGR (0, 0, 255) reads back as RGB (255, 0, 0)."""
    bgr = np.zeros((4, 4, 3), np.uint8)
    bgr[..., 2] = 255
    path = tmp_path / "red.png"
    cv2.imwrite(str(path), bgr)
    rgb = read_camera_png(path, 4, 4)
    assert rgb[0, 0].tolist() == [255, 0, 0]


def test_resize_uses_area_averaging(tmp_path: Path) -> None:
    """INTER_AREA halving = mean of each 2x2 block (a checkerboard becomes flat grey)."""
    rgb = np.zeros((8, 12, 3), np.uint8)
    rgb[::2, ::2] = 200
    rgb[1::2, 1::2] = 200
    path = tmp_path / "board.png"
    write_camera_png(path, rgb)
    small = read_camera_png(path, 4, 6)
    assert small.shape == (4, 6, 3) and small.dtype == np.uint8
    np.testing.assert_array_equal(small, np.full((4, 6, 3), 100, np.uint8))


def test_truncated_png_raises(tmp_path: Path) -> None:
    path = tmp_path / "cut.png"
    write_camera_png(path, np.random.default_rng(1).integers(0, 256, (64, 64, 3), dtype=np.uint8))
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(DataError, match=r"cut\.png: corrupt or truncated camera PNG"):
        read_camera_png(path, 64, 64)


def test_empty_file_raises(tmp_path: Path) -> None:
    path = tmp_path / "empty.png"
    path.write_bytes(b"")
    with pytest.raises(DataError, match=r"empty\.png: corrupt or truncated camera PNG \(0 bytes\)"):
        read_camera_png(path, 8, 8)


def test_missing_file_raises(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"camera image not readable: .*gone\.png"):
        read_camera_png(tmp_path / "gone.png", 8, 8)


def test_grayscale_png_raises(tmp_path: Path) -> None:
    path = tmp_path / "gray.png"
    cv2.imwrite(str(path), np.zeros((4, 4), np.uint8))
    with pytest.raises(DataError, match=r"gray\.png: camera PNG must be 8-bit RGB"):
        read_camera_png(path, 4, 4)


def test_write_rejects_wrong_shape(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"bad\.png: camera image must be \(H, W, 3\) uint8 RGB"):
        write_camera_png(tmp_path / "bad.png", np.zeros((4, 4), np.uint8))
    with pytest.raises(DataError, match=r"float32"):
        write_camera_png(tmp_path / "bad.png", np.zeros((4, 4, 3), np.float32))


def test_resize_camera_keeps_matching_size() -> None:
    rgb = np.random.default_rng(2).integers(0, 256, (8, 12, 3), dtype=np.uint8)
    assert resize_camera(rgb, 8, 12) is rgb
    assert resize_camera(rgb, 4, 6).shape == (4, 6, 3)
