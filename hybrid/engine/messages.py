"""Checks of one pushed sensor message, before it changes any state of the engine.

Each raises :class:`hybrid.errors.DataError` naming the sensor, the stamp, the field, what was
expected and the unit; the plausibility bounds are the project's constants
(``MAX_IMU_GYRO_RPS``, ``MAX_ABS_POSITION_M``...).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from hybrid.constants import MAX_STAMP_US, MIN_STAMP_US
from hybrid.errors import DataError


def check_stamp(sensor: str, t_us: Any) -> int:
    """``t_us`` as an int [µs]: an integer between ``MIN_STAMP_US`` and ``MAX_STAMP_US``."""
    if isinstance(t_us, (bool, np.bool_)) or not isinstance(t_us, (int, np.integer)):
        raise DataError(f"{sensor}: expected an integer microsecond stamp t_us, got "
                        f"{t_us!r} ({type(t_us).__name__})")
    if not MIN_STAMP_US <= int(t_us) <= MAX_STAMP_US:  # checked before any state changes
        raise DataError(f"{sensor}: stamp t={int(t_us)} us outside {MIN_STAMP_US}..{MAX_STAMP_US} us "
                        "(0 .. the year 2100 since the epoch): message rejected")
    return int(t_us)


def check_vector(sensor: str, t_us: int, name: str, value: Any, unit: str, n: int = 3,
                 max_abs: float = np.inf) -> np.ndarray:
    """``value`` as a finite float64 ``(n,)`` vector with every component within ``max_abs``."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise DataError(f"{sensor} at t={t_us} us: {name} must be numeric ({unit}), got "
                        f"{type(value).__name__}") from err
    if a.shape != (n,):
        raise DataError(f"{sensor} at t={t_us} us: {name} expected shape ({n},) [{unit}], got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise DataError(f"{sensor} at t={t_us} us: {name} holds "
                        f"{int(np.size(a) - np.count_nonzero(np.isfinite(a)))} NaN/inf value(s) "
                        f"(expected finite [{unit}])")
    if np.any(np.abs(a) > max_abs):
        raise DataError(f"{sensor} at t={t_us} us: {name} = {a.tolist()} {unit} is outside the "
                        f"plausible range +-{max_abs:.6g} {unit}: message rejected")
    return a


RIGID_TOL = 1e-6  # |R^T R - I| and |det R - 1| a rigid transform may carry from float rounding
MAX_SCAN_STAMP_OFFSET_US = 1_000_000  # a scan's azimuths lie within its one revolution of t_us


def check_pose(T: Any) -> np.ndarray:
    """``T`` as a finite rigid ``(4, 4)`` pose (the first body pose ``T_w_b0``): orthonormal
    rotation with determinant +1, last row ``0 0 0 1``. A scaled or sheared matrix would only
    fail at the first frame, inside the graph."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise DataError(f"Estimator: T_w_b0 must be a finite (4, 4) pose, got shape {T.shape}")
    R = T[:3, :3]
    ortho = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if ortho > RIGID_TOL or abs(np.linalg.det(R) - 1.0) > RIGID_TOL or np.any(T[3] != (0, 0, 0, 1)):
        raise DataError(f"Estimator: T_w_b0 must be a rigid transform (orthonormal rotation, det +1, "
                        f"last row 0 0 0 1), found |R^T R - I| = {ortho:.2e}, det = "
                        f"{np.linalg.det(R):.4f}, last row {T[3].tolist()}")
    return T


def check_cartesian_radar(t_us: int, scan: Any, px: int) -> np.ndarray:
    """A cartesian radar image: ``(px, px)`` float, finite."""
    img = np.asarray(scan)
    if img.shape != (px, px) or img.dtype.kind != "f":
        raise DataError(f"radar scan at t={t_us} us: expected a RadarScan or a ({px}, {px}) "
                        f"float cartesian image, got shape {img.shape} dtype {img.dtype}")
    if not np.all(np.isfinite(img)):
        raise DataError(f"radar scan at t={t_us} us: cartesian image holds NaN/inf values "
                        "(expected finite power in [0, 1])")
    lo, hi = float(img.min()), float(img.max())
    if lo < 0.0 or hi > 1.0:
        raise DataError(f"radar scan at t={t_us} us: cartesian power spans [{lo:.6g}, {hi:.6g}], "
                        "expected [0, 1] (power / 255, as the reader converts it)")
    return img


def check_scan_stamps(t_us: int, scan: Any) -> Any:
    """A polar ``RadarScan`` whose stamps belong to the message stamp ``t_us``: its own stamp and
    every azimuth's (increasing: RadarScan checks that) within :data:`MAX_SCAN_STAMP_OFFSET_US`
    of ``t_us``, increasing along the scan, since the engine places every azimuth by its own
    stamp."""
    from hybrid.data.radar import RadarScan

    if isinstance(scan, RadarScan):
        az = np.asarray(scan.azimuth_t_us, dtype=np.int64)
        if az.size > 1 and not np.all(np.diff(az) > 0):
            k = int(np.argmin(np.diff(az)))
            raise DataError(f"radar scan at t={t_us} us: azimuth stamps must increase along the "
                            f"scan, azimuth {k + 1} is stamped {int(az[k + 1])} us after {int(az[k])} us")
        far = int(np.max(np.abs(az - int(t_us)))) if az.size else 0
        if far > MAX_SCAN_STAMP_OFFSET_US or abs(int(scan.t_us) - int(t_us)) > MAX_SCAN_STAMP_OFFSET_US:
            raise DataError(f"radar scan at t={t_us} us: its own stamp is {int(scan.t_us)} us and its "
                            f"azimuths lie up to {far / 1e6:.3f} s away (expected the message stamp "
                            f"and azimuths within one revolution)")
    return scan


def cartesian_radar(t_us: int, scan: Any, px: int, res_m: float) -> np.ndarray:
    """A pushed radar scan as the ``(px, px)`` float32 cartesian image at ``res_m`` m/px: a
    polar ``RadarScan`` converted with ``polar_to_cartesian``, a cartesian image checked."""
    from hybrid.data.radar import RadarScan, polar_to_cartesian

    if isinstance(scan, RadarScan):
        return polar_to_cartesian(scan, px, res_m)
    return check_cartesian_radar(t_us, scan, px).astype(np.float32, copy=False)


def check_polar_radar(t_us: int, scan: Any, front_end: str) -> Any:
    """A pushed radar scan that must be a polar ``RadarScan`` (a scan matcher's input)."""
    from hybrid.data.radar import RadarScan

    if not isinstance(scan, RadarScan):
        raise DataError(f"radar scan at t={t_us} us: the {front_end} front end reads polar "
                        f"RadarScan messages, got {type(scan).__name__} "
                        f"{getattr(scan, 'shape', '')}")
    return scan


def check_camera(t_us: int, rgb: Any) -> np.ndarray:
    """A camera image: ``(H, W, 3)`` uint8 RGB, not empty."""
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8 or 0 in img.shape:
        raise DataError(f"camera image at t={t_us} us: expected (H, W, 3) uint8 RGB, got shape "
                        f"{img.shape} dtype {img.dtype}")
    return img
