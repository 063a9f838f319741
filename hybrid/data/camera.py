"""Boreas camera images: ``camera/<t_us>.png``, rectified RGB (native 2448 x 2048, 10 Hz).

OpenCV works in BGR; the conversion to and from RGB happens here, at the file boundary, and
nowhere else. Images are resized with ``cv2.INTER_AREA`` (area averaging, no aliasing when
shrinking the native image to the network's size).
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from hybrid.data.fileio import decode_image_source, write_bytes_atomic
from hybrid.errors import DataError


def read_camera_png(source: str | Path | bytes | np.ndarray, height: int, width: int) -> np.ndarray:
    """Read a camera image as RGB and resize it to ``(height, width)``.

    ``source``: a PNG file, encoded image bytes (PNG or JPEG, e.g. a ROS ``CompressedImage``;
    stored BGR as OpenCV decodes them), or an (H, W, 3) uint8 RGB array (a ROS ``rgb8`` image).

    Returns:
        (height, width, 3) uint8 RGB.

    Raises:
        DataError: missing, corrupt or truncated file, or not a 3-channel 8-bit image (names the
            file).
    """
    if height < 1 or width < 1:
        label = source if isinstance(source, (str, Path)) else "camera image"
        raise DataError(f"{label}: camera size must be positive, got {height}x{width} px")
    img, where = decode_image_source(source, "camera", "image")
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] not in (3, 4):
        raise DataError(f"{where}: camera PNG must be 8-bit RGB, got shape {img.shape} {img.dtype}")
    if isinstance(source, np.ndarray):
        rgb = img[..., :3]
    else:
        rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB if img.shape[2] == 3 else cv2.COLOR_BGRA2RGB)
    return resize_camera(np.ascontiguousarray(rgb), height, width)


def resize_camera(rgb: np.ndarray, height: int, width: int) -> np.ndarray:
    """(h, w, 3) uint8 RGB -> (height, width, 3) with ``cv2.INTER_AREA`` (unchanged if the size
    already matches). The one resize of the reader and the streaming estimator."""
    if rgb.shape[:2] != (height, width):
        rgb = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    return rgb


def write_camera_png(path: str | Path, rgb: np.ndarray) -> None:
    """Write a (H, W, 3) uint8 RGB image as PNG, atomically (lossless).

    Raises:
        DataError: wrong shape or dtype (names the file).
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise DataError(f"{path}: camera image must be (H, W, 3) uint8 RGB, got {rgb.shape} "
                        f"{rgb.dtype}")
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - OpenCV cannot fail on a valid uint8 image
        raise DataError(f"{path}: OpenCV could not encode the camera PNG")
    write_bytes_atomic(path, buf.tobytes())
