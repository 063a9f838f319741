"""Plausibility of sensor data: what a road vehicle cannot produce is refused naming the cause."""
from __future__ import annotations

import numpy as np
import pytest

from hybrid.constants import GRAVITY_MPS2
from hybrid.data.imu import ImuData, ImuFrame
from hybrid.data.plausibility import check_imu_plausible, check_radar_intervals, check_scan_not_blank
from hybrid.data.radar import RadarScan
from hybrid.errors import DataError, SyncError

T0 = 1_600_000_000_000_000


def _imu(omega_z=0.0, acc=(0.0, 0.0, GRAVITY_MPS2), gravity=True, seconds=10.0) -> ImuData:
    t = T0 + np.arange(int(seconds * 200)) * 5000
    rng = np.random.default_rng(0)
    omega = np.tile([0.0, 0.0, omega_z], (len(t), 1)) + 0.01 * rng.standard_normal((len(t), 3))
    a = np.tile(acc, (len(t), 1)) + 0.2 * rng.standard_normal((len(t), 3))
    return ImuData(t, omega, a, ImuFrame.APPLANIX, gravity)


def test_a_plausible_drive_passes():
    check_imu_plausible(_imu(omega_z=0.5), "imu.csv")
    check_imu_plausible(_imu(acc=(0.0, 0.0, 0.0), gravity=False), "imu.csv")


def test_a_pothole_spike_passes():
    imu = _imu()
    acc = imu.acc.copy()
    acc[500:502] = [0.0, 0.0, 6 * GRAVITY_MPS2]  # 10 ms at 6 g
    check_imu_plausible(ImuData(imu.t_us, imu.omega, acc, ImuFrame.APPLANIX, True), "imu.csv")


@pytest.mark.parametrize("imu, words", [
    (_imu(omega_z=np.degrees(0.5)), "deg/s"),
    (_imu(acc=(0.0, 0.0, 1.0)), "looks like g"),
    (_imu(acc=(0.0, 0.0, -GRAVITY_MPS2)), "upside down"),
    (_imu(acc=(GRAVITY_MPS2, 0.0, 0.0)), "T_applanix_imu"),
    (_imu(acc=(0.0, 0.0, 0.0)), "gravity removed"),
    (_imu(gravity=False), "data.imu_gravity=included"),
    (_imu(acc=(5 * GRAVITY_MPS2, 0.0, GRAVITY_MPS2)), "specific force"),
], ids=["deg-per-s", "in-g", "flipped", "sideways", "removed-read-as-included", "included-read-as-removed",
        "sustained-5g"])
def test_implausible_imu_is_refused(imu, words):
    with pytest.raises(DataError, match=words):
        check_imu_plausible(imu, "imu.csv")


def _scan(power: np.ndarray) -> RadarScan:
    n = power.shape[0]
    return RadarScan.from_azimuths(T0 + np.arange(n) * 600, np.arange(n) * (5600 // n), power, 0.25)


def test_blank_and_near_blank_scans_are_refused():
    rng = np.random.default_rng(1)
    check_scan_not_blank(_scan(rng.integers(0, 255, (64, 32), dtype=np.uint8)), "ok.png")
    with pytest.raises(DataError, match="blank.png: blank radar scan"):
        check_scan_not_blank(_scan(np.zeros((64, 32), np.uint8)), "blank.png")
    near = np.zeros((64, 32), np.uint8)
    near[0, :5] = 200  # 0.2 % of cells
    with pytest.raises(DataError, match="blank radar scan"):
        check_scan_not_blank(_scan(near), "near.png")
    with pytest.raises(DataError, match="std 0"):
        check_scan_not_blank(_scan(np.full((64, 32), 80, np.uint8)), "flat.png")


def test_scans_closer_than_a_radar_can_spin_are_refused(tmp_path):
    from pathlib import Path

    stamps = np.array([T0, T0 + 250_000, T0 + 250_001])
    paths = [Path(f"{t}.png") for t in stamps]
    check_radar_intervals(stamps[:2], paths[:2])
    with pytest.raises(SyncError, match=rf"{T0 + 250_001}\.png: radar scan 1 µs after {T0 + 250_000}\.png"):
        check_radar_intervals(stamps, paths)
