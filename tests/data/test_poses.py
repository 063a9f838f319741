"""Tests of hybrid/data/poses.py: Boreas pose CSV reader/writer and PoseTable."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hybrid.data.poses import POSE_CSV_HEADER, PoseTable, read_pose_csv, write_pose_csv
from hybrid.errors import DataError, SyncError
from hybrid.geometry import boreas_rotation, make_pose, rot_z

DEMO = Path("/work/shared/boreas-demo/gt/boreas-2021-08-05-13-34/applanix")
ROW = "1628184886518266,623425.5,4848821.0,153.85,1.0,2.0,0.5,0.01,-0.02,0.57,0.3,0.2,0.1"


def _random_table(n: int = 20, seed: int = 0) -> PoseTable:
    rng = np.random.default_rng(seed)
    t_us = 1628184886518266 + np.cumsum(rng.integers(1, 200_000, n))
    R = boreas_rotation(rng.uniform(-0.3, 0.3, n), rng.uniform(-0.3, 0.3, n), rng.uniform(-3, 3, n))
    T = make_pose(R, rng.normal(0, 1e3, (n, 3)) + [623425.0, 4848821.0, 150.0])
    return PoseTable(t_us, T, rng.normal(0, 10, (n, 3)), rng.normal(0, 0.3, (n, 3)))


def _write(tmp_path: Path, lines: list[str], name: str = "poses.csv") -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("digits", [16, 19])
def test_round_trip_exact(tmp_path: Path, digits: int) -> None:
    table = _random_table()
    path = tmp_path / "p.csv"
    write_pose_csv(path, table, stamp_digits=digits)
    back = read_pose_csv(path)
    np.testing.assert_array_equal(back.t_us, table.t_us)
    np.testing.assert_array_equal(back.T_enu_sensor[:, :3, 3], table.T_enu_sensor[:, :3, 3])
    np.testing.assert_array_equal(back.vel_enu, table.vel_enu)
    np.testing.assert_array_equal(back.omega_sensor, table.omega_sensor)
    np.testing.assert_allclose(back.T_enu_sensor, table.T_enu_sensor, atol=1e-12)
    first = path.read_text().splitlines()[1].split(",")[0]
    assert len(first) == digits
    assert [p.name for p in tmp_path.iterdir()] == ["p.csv"]  # no temp file left behind


def test_rewrite_of_real_file_is_stable(tmp_path: Path) -> None:
    src = read_pose_csv(DEMO / "radar_poses.csv")
    write_pose_csv(tmp_path / "a.csv", src, stamp_digits=19)
    a = read_pose_csv(tmp_path / "a.csv")
    np.testing.assert_array_equal(a.t_us, src.t_us)
    np.testing.assert_allclose(a.T_enu_sensor, src.T_enu_sensor, atol=1e-9)


def test_real_lidar_and_ns_radar_stamps() -> None:
    lidar = read_pose_csv(DEMO / "lidar_poses.csv")
    assert len(lidar) == 10790 and lidar.t_us.dtype == np.int64
    assert lidar.t_us[0] == 1628184886518266
    np.testing.assert_allclose(lidar.positions_enu[0], [623425.5423358922, 4848821.001065103, 153.8522774607978])
    radar = read_pose_csv(DEMO / "radar_poses.csv")  # 19-digit ns stamps in the file
    assert radar.t_us[0] == 1628184886551599  # 1628184886551599081 ns truncated to us
    assert np.all(np.diff(radar.t_us) > 200_000)  # 4 Hz


def test_column_order_and_orientation(tmp_path: Path) -> None:
    row = "1000000,1.0,2.0,3.0,4.0,5.0,6.0,0.0,0.0,1.5707963267948966,0.3,0.2,0.1"
    table = read_pose_csv(_write(tmp_path, [POSE_CSV_HEADER, row]))
    np.testing.assert_array_equal(table.omega_sensor[0], [0.1, 0.2, 0.3])  # [x, y, z]
    np.testing.assert_array_equal(table.vel_enu[0], [4.0, 5.0, 6.0])
    # heading = +90 deg: R_enu_sensor = Rz(heading)^T, so the sensor x axis points to -north (ENU)
    np.testing.assert_allclose(table.T_enu_sensor[0, :3, 0], [0.0, -1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(table.T_enu_sensor[0, :3, :3], rot_z(np.pi / 2).T, atol=1e-15)


@pytest.mark.parametrize(
    ("lines", "exc", "needle"),
    [
        ([], DataError, "empty pose CSV"),
        ([POSE_CSV_HEADER], DataError, "no pose rows"),
        ([POSE_CSV_HEADER.replace("heading", "yaw"), ROW], DataError, ":1: wrong header"),
        ([POSE_CSV_HEADER, ROW + ",7"], DataError, ":2: expected 13 comma-separated columns, found 14"),
        ([POSE_CSV_HEADER, ROW.replace("623425.5", "abc")], DataError, ":2: column 'easting' is not a number"),
        ([POSE_CSV_HEADER, ROW.replace("153.85", "nan")], DataError, ":2: column 'altitude' is not finite"),
        ([POSE_CSV_HEADER, ROW.replace("0.57", "inf")], DataError, ":2: column 'heading' is not finite"),
        ([POSE_CSV_HEADER, ROW.replace("1628184886518266", "1628184886518266.5")], DataError,
         ":2: GPSTime must be a non-negative integer"),
        ([POSE_CSV_HEADER, ROW.replace("1628184886518266", "16281848865182661")], DataError,
         ":2: GPSTime '16281848865182661' has 17 digits"),
        ([POSE_CSV_HEADER, ROW, ROW], SyncError, ":3: duplicate stamp 1628184886518266 us"),
        ([POSE_CSV_HEADER, ROW, ROW.replace("1628184886518266", "1628184886518000")], SyncError,
         ":3: decreasing stamp 1628184886518000 us after 1628184886518266 us"),
    ],
)
def test_malformed_files(tmp_path: Path, lines: list[str], exc: type, needle: str) -> None:
    path = _write(tmp_path, lines, "bad_poses.csv")
    with pytest.raises(exc, match=None) as info:
        read_pose_csv(path)
    assert info.type is exc
    assert "bad_poses.csv" in str(info.value) and needle in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="nope.csv: pose CSV not found"):
        read_pose_csv(tmp_path / "nope.csv")


def test_write_rejects_bad_stamp_digits(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="stamp_digits must be 16 or 19, got 13"):
        write_pose_csv(tmp_path / "x.csv", _random_table(), stamp_digits=13)
    small = PoseTable(np.array([0, 5]), np.tile(np.eye(4), (2, 1, 1)), np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(DataError, match="19-digit ns stamps need 16-digit us stamps, found 0 us"):
        write_pose_csv(tmp_path / "x.csv", small, stamp_digits=19)


def test_table_validation_and_immutability() -> None:
    with pytest.raises(ValueError, match=r"vel_enu: expected shape \(2, 3\), got \(3, 3\)"):
        PoseTable(np.array([1, 2]), np.tile(np.eye(4), (2, 1, 1)), np.zeros((3, 3)), np.zeros((2, 3)))
    with pytest.raises(SyncError, match="strictly increasing; index 1 has 1 us after 1 us"):
        PoseTable(np.array([1, 1]), np.tile(np.eye(4), (2, 1, 1)), np.zeros((2, 3)), np.zeros((2, 3)))
    table = _random_table(3)
    with pytest.raises(ValueError, match="read-only"):
        table.vel_enu[0, 0] = 1.0


def test_slice_time_inclusive() -> None:
    table = _random_table(10)
    sub = table.slice_time(int(table.t_us[2]), int(table.t_us[5]))
    np.testing.assert_array_equal(sub.t_us, table.t_us[2:6])
    np.testing.assert_array_equal(sub.T_enu_sensor, table.T_enu_sensor[2:6])
    with pytest.raises(SyncError, match="no pose in"):
        table.slice_time(0, 10)
    with pytest.raises(SyncError, match="reversed interval"):
        table.slice_time(int(table.t_us[5]), int(table.t_us[2]))


def test_interpolate() -> None:
    T0, T1 = np.eye(4), make_pose(rot_z(0.2), [2.0, 4.0, -6.0])
    table = PoseTable(np.array([1000, 3000]), np.stack([T0, T1]), np.zeros((2, 3)), np.zeros((2, 3)))
    out = table.interpolate(np.array([1000, 2000, 3000]))
    np.testing.assert_allclose(out[0], T0, atol=1e-15)
    np.testing.assert_allclose(out[2], T1, atol=1e-12)
    np.testing.assert_allclose(out[1], make_pose(rot_z(0.1), [1.0, 2.0, -3.0]), atol=1e-12)
    with pytest.raises(SyncError, match="query 3001 us outside the pose span"):
        table.interpolate(np.array([2000, 3001]))


def test_written_file_has_normal_permissions(tmp_path: Path) -> None:
    write_pose_csv(tmp_path / "p.csv", _random_table(2))
    reference = tmp_path / "ref.txt"
    reference.write_text("x")  # created with the process umask, like open() would
    assert (tmp_path / "p.csv").stat().st_mode & 0o777 == reference.stat().st_mode & 0o777
