"""Tests of hybrid/data/imu.py: CSV round trip, column order, frames, resampling, bad files."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hybrid.constants import GRAVITY_MPS2
from hybrid.data.calib import Calibration
from hybrid.data.imu import (ImuData, ImuFrame, from_body, read_imu_csv, resample_imu, slice_imu,
                             to_body, write_imu_csv)
from hybrid.errors import DataError, SyncError
from hybrid.geometry import make_pose, rot_x, rot_z

T0_US = 1_630_000_000_000_000
HEADER = "GPSTime,angvel_z,angvel_y,angvel_x,accelz,accely,accelx"


def random_imu(n: int = 50, seed: int = 0) -> ImuData:
    rng = np.random.default_rng(seed)
    t_us = T0_US + np.cumsum(rng.integers(4000, 6000, n))
    return ImuData(t_us, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 3)


@pytest.mark.parametrize("stamp_digits", [16, 19])
def test_csv_round_trip_is_exact(tmp_path: Path, stamp_digits: int) -> None:
    imu = random_imu()
    path = tmp_path / "imu_raw.csv"
    write_imu_csv(path, imu, stamp_digits=stamp_digits)
    back = read_imu_csv(path, frame="imu", gravity_included=True)
    np.testing.assert_array_equal(back.t_us, imu.t_us)
    np.testing.assert_array_equal(back.omega, imu.omega)
    np.testing.assert_array_equal(back.acc, imu.acc)
    assert back.frame is ImuFrame.IMU and back.gravity_included


def test_column_order_is_z_y_x(tmp_path: Path) -> None:
    path = tmp_path / "imu.csv"
    path.write_text(f"{HEADER}\n{T0_US},3,2,1,6,5,4\n{T0_US + 5000},3,2,1,6,5,4\n")
    imu = read_imu_csv(path, frame=ImuFrame.APPLANIX, gravity_included=False)
    np.testing.assert_array_equal(imu.omega[0], [1, 2, 3])
    np.testing.assert_array_equal(imu.acc[0], [4, 5, 6])
    assert imu.frame is ImuFrame.APPLANIX and not imu.gravity_included
    write_imu_csv(path, imu)
    assert path.read_text().splitlines()[1] == f"{T0_US},3.0,2.0,1.0,6.0,5.0,4.0"


def test_nanosecond_stamps_are_scaled(tmp_path: Path) -> None:
    path = tmp_path / "imu.csv"
    path.write_text(f"{HEADER}\n{T0_US * 1000 + 999},0,0,0,0,0,0\n{(T0_US + 5) * 1000},0,0,0,0,0,0\n")
    np.testing.assert_array_equal(read_imu_csv(path).t_us, [T0_US, T0_US + 5])


def test_to_body_with_default_calibration() -> None:
    """Default raw frame x back, y left, z down: a level IMU at rest reads -g on its z; in the
    body frame (z up) that is +g; a left turn (+yaw in body) is -z in the raw frame."""
    calib = Calibration(T_applanix_lidar=np.eye(4))
    raw = ImuData(T0_US + np.arange(2), np.tile([0.0, 0.0, -0.2], (2, 1)),
                  np.tile([1.0, 0.0, -GRAVITY_MPS2], (2, 1)), ImuFrame.IMU)
    body = to_body(raw, calib)
    assert body.frame is ImuFrame.APPLANIX and body.gravity_included
    np.testing.assert_allclose(body.omega[0], [0.0, 0.0, 0.2])
    np.testing.assert_allclose(body.acc[0], [0.0, -1.0, GRAVITY_MPS2])  # x back = -forward
    assert to_body(body, calib) is body


def test_to_body_from_body_round_trip() -> None:
    calib = Calibration(T_applanix_lidar=np.eye(4),
                        T_applanix_imu=make_pose(rot_z(0.3) @ rot_x(2.0), np.array([0.1, 0.2, 0.3])))
    raw = random_imu(seed=3)
    back = from_body(to_body(raw, calib), calib)
    assert back.frame is ImuFrame.IMU
    np.testing.assert_allclose(back.omega, raw.omega, atol=1e-12)
    np.testing.assert_allclose(back.acc, raw.acc, atol=1e-12)
    # the norms are frame-invariant
    np.testing.assert_allclose(np.linalg.norm(to_body(raw, calib).acc, axis=1),
                               np.linalg.norm(raw.acc, axis=1))


def _linear_imu() -> ImuData:
    """omega = (t, 2t, 3t), acc = (-t, 0, 1) with t in ms since T0 (exact for linear interp)."""
    t_us = T0_US + np.arange(0, 100_001, 5_000)
    t_ms = (t_us - T0_US) / 1000.0
    return ImuData(t_us, np.stack([t_ms, 2 * t_ms, 3 * t_ms], 1),
                   np.stack([-t_ms, 0 * t_ms, 1 + 0 * t_ms], 1), ImuFrame.APPLANIX)


def test_resample_is_uniform_linear_acc_first() -> None:
    imu = _linear_imu()
    out = resample_imu(imu, T0_US + 12_300, T0_US + 87_700, n=48)
    assert out.shape == (48, 6)
    t_ms = np.linspace(12.3, 87.7, 48)
    np.testing.assert_allclose(out[:, 0], -t_ms, atol=1e-9)  # acc x first
    np.testing.assert_allclose(out[:, 2], 1.0)
    np.testing.assert_allclose(out[:, 3:], np.stack([t_ms, 2 * t_ms, 3 * t_ms], 1), atol=1e-9)


def test_slice_has_exact_end_samples() -> None:
    imu = _linear_imu()
    t0, t1 = T0_US + 12_300, T0_US + 30_000  # t1 on a raw sample
    part = slice_imu(imu, t0, t1)
    np.testing.assert_array_equal(part.t_us, [t0, T0_US + 15_000, T0_US + 20_000, T0_US + 25_000, t1])
    np.testing.assert_allclose(part.omega[0], [12.3, 24.6, 36.9])
    np.testing.assert_allclose(part.omega[-1], [30.0, 60.0, 90.0])
    assert part.frame is imu.frame


def test_resample_outside_span_raises() -> None:
    with pytest.raises(SyncError, match=r"do not cover"):
        resample_imu(_linear_imu(), T0_US - 1, T0_US + 50_000)
    with pytest.raises(SyncError, match=r"empty or reversed"):
        slice_imu(_linear_imu(), T0_US + 50_000, T0_US + 50_000)


# --- malformed files: one test each, naming file and line ----------------------------------

def _write(tmp_path: Path, body: str, name: str = "imu_raw.csv") -> Path:
    path = tmp_path / name
    path.write_text(f"{HEADER}\n{T0_US},0,0,0,0,0,9.8\n" + body)
    return path


def test_nan_row_raises(tmp_path: Path) -> None:
    path = _write(tmp_path, f"{T0_US + 5000},0,nan,0,0,0,9.8\n")
    with pytest.raises(DataError, match=r"imu_raw\.csv:3: column angvel_y is nan"):
        read_imu_csv(path)


def test_inf_row_raises(tmp_path: Path) -> None:
    path = _write(tmp_path, f"{T0_US + 5000},0,0,0,0,0,inf\n")
    with pytest.raises(DataError, match=r"imu_raw\.csv:3: column accelx is inf"):
        read_imu_csv(path)


def test_wrong_column_count_raises(tmp_path: Path) -> None:
    path = _write(tmp_path, f"{T0_US + 5000},0,0,0,0,0\n")
    with pytest.raises(DataError, match=r"imu_raw\.csv:3: expected 7 comma-separated columns .* found 6"):
        read_imu_csv(path)


def test_non_numeric_field_raises(tmp_path: Path) -> None:
    path = _write(tmp_path, f"{T0_US + 5000},0,0,0,abc,0,0\n")
    with pytest.raises(DataError, match=r"imu_raw\.csv:3: column accelz is not a number: 'abc'"):
        read_imu_csv(path)


def test_non_integer_stamp_raises(tmp_path: Path) -> None:
    path = _write(tmp_path, "1630000000.005,0,0,0,0,0,0\n")
    with pytest.raises(DataError, match=r"imu_raw\.csv:3: stamp '1630000000.005' is not an integer"):
        read_imu_csv(path)


def test_non_monotonic_stamps_raise(tmp_path: Path) -> None:
    path = _write(tmp_path, f"{T0_US + 5000},0,0,0,0,0,0\n{T0_US + 4000},0,0,0,0,0,0\n")
    with pytest.raises(SyncError, match=r"imu_raw\.csv:4: non-monotonic IMU stamp"):
        read_imu_csv(path)


def test_duplicate_stamps_raise(tmp_path: Path) -> None:
    path = _write(tmp_path, f"{T0_US},0,0,0,0,0,0\n")
    with pytest.raises(SyncError, match=r"imu_raw\.csv:3: duplicate IMU stamp"):
        read_imu_csv(path)


def test_wrong_header_raises(tmp_path: Path) -> None:
    path = tmp_path / "imu.csv"
    path.write_text(f"GPSTime,angvel_x,angvel_y,angvel_z,accelx,accely,accelz\n{T0_US},0,0,0,0,0,0\n")
    with pytest.raises(DataError, match=r"imu\.csv:1: wrong IMU header"):
        read_imu_csv(path)


def test_empty_and_missing_files_raise(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"IMU file not found: .*none\.csv"):
        read_imu_csv(tmp_path / "none.csv")
    (tmp_path / "hdr.csv").write_text(HEADER + "\n")
    with pytest.raises(DataError, match=r"hdr\.csv: IMU file has a header but no data rows"):
        read_imu_csv(tmp_path / "hdr.csv")
    (tmp_path / "blank.csv").write_text("")
    with pytest.raises(DataError, match=r"blank\.csv: empty IMU file"):
        read_imu_csv(tmp_path / "blank.csv")


def test_imudata_rejects_bad_shapes() -> None:
    with pytest.raises(DataError, match=r"ImuData.acc: expected shape \(2, 3\)"):
        ImuData(T0_US + np.arange(2), np.zeros((2, 3)), np.zeros((2, 2)))


def test_stamp_with_wrong_digit_count_raises(tmp_path: Path) -> None:
    path = _write(tmp_path, f"{T0_US * 10},0,0,0,0,0,0\n")  # 17 digits: neither µs nor ns
    with pytest.raises(DataError, match=r"imu_raw\.csv:3: stamp '16300000000000000' is not an integer"):
        read_imu_csv(path)
    path = _write(tmp_path, "9999999999999999999,0,0,0,0,0,0\n")
    with pytest.raises(DataError, match=r"imu_raw\.csv:3: stamp '9999999999999999999' exceeds int64"):
        read_imu_csv(path)
