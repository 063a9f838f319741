"""Plausibility of sensor data that reads fine but cannot come from a road vehicle.

A file in the wrong units or frame parses without error and then gives a wrong trajectory
without a word; these checks refuse it in one line naming the file and the likely cause.
Robust statistics only: a quarter-second mean (no pothole spike trips it) and the mean over the
first seconds for gravity.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hybrid.constants import (
    GRAVITY_CHECK_S,
    GRAVITY_MAX_TILT_DEG,
    GRAVITY_MPS2,
    GRAVITY_NORM_TOL,
    MAX_SUSTAINED_ACC_MPS2,
    MAX_SUSTAINED_GYRO_RPS,
    MIN_RADAR_INTERVAL_S,
    MIN_RADAR_NONZERO_FRACTION,
    MIN_RADAR_POWER_STD,
    SUSTAINED_WINDOW_S,
    US_PER_S,
)
from hybrid.data.imu import ImuData, ImuFrame
from hybrid.data.radar import RadarScan
from hybrid.errors import DataError, SyncError

DEG_PER_RAD = 180.0 / math.pi


def _sustained_max(t_us: np.ndarray, norm: np.ndarray) -> tuple[float, int, int]:
    """Largest mean of ``norm`` over any ``SUSTAINED_WINDOW_S`` window, and that window's
    first and end index (a running mean through cumulative sums, O(N))."""
    csum = np.concatenate([[0.0], np.cumsum(norm)])
    end = np.searchsorted(t_us, t_us + int(SUSTAINED_WINDOW_S * US_PER_S), side="left")
    count = end - np.arange(len(t_us))
    full = end < len(t_us)  # windows cut by the end of the file are too short to judge
    if not full.any():
        full = count > 0
    means = np.where(full, (csum[end] - csum[:-1]) / np.maximum(count, 1), 0.0)
    i = int(np.argmax(means))
    return float(means[i]), i, int(end[i])


def check_imu_plausible(imu: ImuData, path: str | Path) -> None:
    """Refuse IMU samples (body frame: x right, y forward, z up) no road vehicle produces.

    Raises:
        DataError: sustained rates or specific force beyond a car's, or gravity of the wrong
            size or direction at the start (names the file and the likely cause).
    """
    if imu.frame is not ImuFrame.APPLANIX:
        raise DataError(f"{path}: the plausibility check needs body-frame samples, got {imu.frame.value}")
    if len(imu) < 2:
        return
    gyro, i, e = _sustained_max(imu.t_us, np.linalg.norm(imu.omega, axis=1))
    if gyro > MAX_SUSTAINED_GYRO_RPS:
        pinned = np.ptp(imu.omega[i:max(e, i + 1)], axis=0).max() < 1e-9  # one value held: a clipped sensor
        cause = ("a saturated gyro (one value held)" if pinned else
                 "the file looks like deg/s, not rad/s" if gyro / DEG_PER_RAD <= MAX_SUSTAINED_GYRO_RPS
                 else "a corrupt gyro")
        raise DataError(f"{path}: angular rate of {gyro:.3g} rad/s held for {SUSTAINED_WINDOW_S:g} s "
                        f"from {int(imu.t_us[i])} µs; a road vehicle stays below "
                        f"{MAX_SUSTAINED_GYRO_RPS:g} rad/s ({cause})")
    g_ref = GRAVITY_MPS2 if imu.gravity_included else 0.0
    acc_dyn = imu.acc - np.array([0.0, 0.0, g_ref])
    acc, i, _ = _sustained_max(imu.t_us, np.linalg.norm(acc_dyn, axis=1))
    if acc > MAX_SUSTAINED_ACC_MPS2:
        raise DataError(f"{path}: specific force {acc:.3g} m/s^2 away from gravity, held for "
                        f"{SUSTAINED_WINDOW_S:g} s from {int(imu.t_us[i])} µs; a road vehicle stays "
                        f"within {MAX_SUSTAINED_ACC_MPS2:.3g} m/s^2 (a saturated or corrupt "
                        "accelerometer, or units other than m/s^2)")
    _check_gravity(imu, path)


def _check_gravity(imu: ImuData, path: str | Path) -> None:
    """The mean specific force over the first seconds is gravity: +g up when the file includes
    it, about zero when it was removed."""
    first = imu.t_us <= imu.t_us[0] + int(GRAVITY_CHECK_S * US_PER_S)
    mean = imu.acc[first].mean(axis=0)
    norm = float(np.linalg.norm(mean))
    if not imu.gravity_included:
        if abs(norm - GRAVITY_MPS2) < GRAVITY_NORM_TOL * GRAVITY_MPS2:
            raise DataError(f"{path}: mean acceleration over the first {GRAVITY_CHECK_S:g} s is "
                            f"{norm:.3g} m/s^2, gravity's size, but the file is read as gravity "
                            "removed; set data.imu_gravity=included")
        return
    if abs(norm - GRAVITY_MPS2) > GRAVITY_NORM_TOL * GRAVITY_MPS2:
        near_g = abs(norm - 1.0) < GRAVITY_NORM_TOL
        cause = ("the file looks like g, not m/s^2" if near_g else
                 "gravity removed from a file read as including it (data.imu_file / data.imu_gravity)"
                 if norm < 0.3 * GRAVITY_MPS2 else "units other than m/s^2")
        raise DataError(f"{path}: mean specific force over the first {GRAVITY_CHECK_S:g} s is "
                        f"{norm:.3g} m/s^2, expected gravity's {GRAVITY_MPS2:.3g} ({cause})")
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, mean[2] / norm))))
    if tilt > GRAVITY_MAX_TILT_DEG:
        cause = ("upside down: a flipped z axis or gravity of the wrong sign" if tilt > 180.0 - GRAVITY_MAX_TILT_DEG
                 else "calib/T_applanix_imu does not match the IMU's axes")
        raise DataError(f"{path}: gravity over the first {GRAVITY_CHECK_S:g} s points {tilt:.0f} deg "
                        f"away from the body's up axis ({cause})")


def check_scan_not_blank(scan: RadarScan, where: str | Path) -> None:
    """Refuse a radar scan without returns (a reader skips it like an unreadable one).

    Raises:
        DataError: power non-zero in too few cells, or nearly constant.
    """
    power = scan.power[scan.valid] if scan.valid.any() else scan.power
    nonzero = float((power > 0).mean()) if power.size else 0.0
    std = float(power.std()) if power.size else 0.0
    if nonzero < MIN_RADAR_NONZERO_FRACTION or std < MIN_RADAR_POWER_STD:
        raise DataError(f"{where}: blank radar scan (power non-zero in {100 * nonzero:.2g} % of "
                        f"cells, std {std:.2g}); no returns to match")


def check_radar_intervals(stamps_us: np.ndarray, paths: list[Path]) -> None:
    """Refuse scans closer than any spinning radar can produce (a duplicated file).

    Raises:
        SyncError: names both files and their interval.
    """
    steps = np.diff(np.asarray(stamps_us, np.int64))
    close = steps < int(MIN_RADAR_INTERVAL_S * US_PER_S)
    if np.any(close):
        i = int(np.argmax(close))
        raise SyncError(f"{paths[i + 1]}: radar scan {int(steps[i])} µs after {paths[i].name}; "
                        f"a spinning radar's scans are at least {MIN_RADAR_INTERVAL_S * 1e3:g} ms "
                        "apart (a duplicated file?)")
