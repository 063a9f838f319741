"""Tests of hybrid/data/calib.py on synthetic files and the real boreas-demo calibrations."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from hybrid.data.calib import (DEFAULT_T_APPLANIX_IMU, Calibration, check_rigid, read_calibration,
                               read_matrix, write_calibration, write_matrix)
from hybrid.data.poses import read_pose_csv
from hybrid.errors import CalibrationError
from hybrid.geometry import inverse, make_pose, rot_x, rot_z

GT = Path("/work/shared/boreas-demo/gt")
OBJECTS = GT / "boreas-objects-v1/calib"
SEQ = GT / "boreas-2021-08-05-13-34"


def _forward_alignment(poses_csv: Path, T_applanix_sensor: np.ndarray) -> np.ndarray:
    """Cosine between the Applanix y axis (forward) and the ENU velocity, for speed > 2 m/s."""
    table = read_pose_csv(poses_csv)
    T_enu_applanix = table.T_enu_sensor @ inverse(T_applanix_sensor)
    speed = np.linalg.norm(table.vel_enu, axis=1)
    fast = speed > 2.0
    return np.einsum("ni,ni->n", T_enu_applanix[fast, :3, 1], table.vel_enu[fast] / speed[fast, None])


def test_read_real_objects_calibration() -> None:
    calib = read_calibration(OBJECTS)
    assert calib.defaulted == ("T_applanix_imu",)
    np.testing.assert_allclose(calib.K, [[1460.98, 0, 1230.0], [0, 1460.93, 1035.08], [0, 0, 1]])
    assert calib.P_camera.shape == (3, 4)
    np.testing.assert_allclose(calib.T_applanix_radar, calib.T_applanix_lidar @ np.linalg.inv(calib.T_radar_lidar),
                               atol=1e-12)
    # radar z is down, 0.66 m above the Applanix origin (0.45 lidar + 0.21); camera looks forward (+y)
    np.testing.assert_allclose(calib.T_applanix_radar[:3, 2], [0, 0, -1], atol=1e-12)
    assert calib.T_applanix_radar[2, 3] == pytest.approx(0.66)
    assert calib.T_applanix_camera[:3, 2] @ [0, 1, 0] > 0.99
    np.testing.assert_array_equal(calib.T_applanix_imu, DEFAULT_T_APPLANIX_IMU)
    assert np.linalg.det(DEFAULT_T_APPLANIX_IMU[:3, :3]) == pytest.approx(1.0)  # right-handed


def test_real_lidar_poses_point_along_velocity() -> None:
    """DESIGN §4 check: lidar poses mapped to the Applanix frame have y (forward) along velocity."""
    calib = read_calibration(SEQ / "calib")
    dot = _forward_alignment(SEQ / "applanix/lidar_poses.csv", calib.T_applanix_lidar)
    assert dot.size > 7000
    # Side slip in turns and road grade keep a few samples below 0.999 (min ~0.98 on this drive).
    assert np.median(dot) >= 0.9995 and np.mean(dot >= 0.999) > 0.85 and dot.min() > 0.97
    wrong = _forward_alignment(SEQ / "applanix/lidar_poses.csv", inverse(calib.T_applanix_lidar))
    assert np.median(wrong) < 0.9


@pytest.mark.parametrize("sensor", ["radar", "camera"])
def test_estimated_extrinsics_on_real_sequence(sensor: str) -> None:
    """The sequence calib has only T_applanix_lidar: radar/camera extrinsics come from the poses."""
    calib = read_calibration(SEQ / "calib")
    assert {"T_radar_lidar", "T_camera_lidar", "P_camera", "T_applanix_imu"} == set(calib.defaulted)
    T = calib.T_applanix_radar if sensor == "radar" else calib.T_applanix_camera
    dot = _forward_alignment(SEQ / f"applanix/{sensor}_poses.csv", T)
    assert np.median(dot) >= 0.9995
    # Without the pose files, the vehicle-fixed objects-v1 mounting is used: ~2 deg off only.
    fallback = Calibration(calib.T_applanix_lidar)
    T_fb = fallback.T_applanix_radar if sensor == "radar" else fallback.T_applanix_camera
    assert np.median(_forward_alignment(SEQ / f"applanix/{sensor}_poses.csv", T_fb)) > 0.998


def test_write_read_round_trip(tmp_path: Path) -> None:
    calib = Calibration(make_pose(rot_z(0.3) @ rot_x(0.01), [0.1, -0.2, 0.3]),
                        T_applanix_imu=make_pose(rot_x(np.pi), [0.0, 0.1, 0.0]))
    write_calibration(tmp_path / "calib", calib)
    back = read_calibration(tmp_path / "calib")
    assert back.defaulted == ()
    for name in ("T_applanix_lidar", "T_radar_lidar", "T_camera_lidar", "P_camera", "T_applanix_imu"):
        np.testing.assert_allclose(getattr(back, name), getattr(calib, name), atol=1e-14, err_msg=name)


def test_matrix_round_trip_exact(tmp_path: Path) -> None:
    M = np.random.default_rng(3).normal(size=(3, 4)) * 1e3
    write_matrix(tmp_path / "m.txt", M)
    np.testing.assert_array_equal(read_matrix(tmp_path / "m.txt", (3, 4)), M)
    assert [p.name for p in tmp_path.iterdir()] == ["m.txt"]


def test_stored_4x4_projection_keeps_3x4(tmp_path: Path) -> None:
    shutil.copy(OBJECTS / "P_camera.txt", tmp_path / "P_camera.txt")
    shutil.copy(SEQ / "calib/T_applanix_lidar.txt", tmp_path / "T_applanix_lidar.txt")
    calib = read_calibration(tmp_path)
    assert calib.P_camera.shape == (3, 4) and "P_camera" not in calib.defaulted
    assert calib.K[0, 0] == 1460.98


def _calib_dir(tmp_path: Path, name: str, text: str) -> Path:
    d = tmp_path / "calib"
    d.mkdir(exist_ok=True)
    shutil.copy(SEQ / "calib/T_applanix_lidar.txt", d / "T_applanix_lidar.txt")
    (d / f"{name}.txt").write_text(text)
    return d


@pytest.mark.parametrize(
    ("name", "text", "needle"),
    [
        ("T_radar_lidar", "1 0 0 0\n0 1 0 0\n0 0 1 0\n", "T_radar_lidar.txt: expected a 4x4 matrix, found 3x4"),
        ("T_radar_lidar", "1 0 0 0\n0 1 x 0\n0 0 1 0\n0 0 0 1\n", "T_radar_lidar.txt:2: non-numeric matrix entry"),
        ("T_radar_lidar", "1 0 0 0\n0 1 0\n0 0 1 0\n0 0 0 1\n", "T_radar_lidar.txt:2: ragged matrix; expected 4 columns, found 3"),
        ("T_radar_lidar", "1 0 0 0\n0 1 0 nan\n0 0 1 0\n0 0 0 1\n", "T_radar_lidar.txt:2: non-finite"),
        ("T_camera_lidar", "1 0 0 0\n0 1 0 0\n0 0 -1 0\n0 0 0 1\n", "T_camera_lidar.txt: rotation is not rigid"),
        ("T_camera_lidar", "1.1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n", "T_camera_lidar.txt: rotation is not rigid"),
        ("T_applanix_imu", "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n", "T_applanix_imu.txt: bottom row must be [0 0 0 1]"),
        ("T_applanix_imu", "", "T_applanix_imu.txt: empty calibration file"),
        ("P_camera", "1 0 0\n0 1 0\n0 0 1\n", "P_camera.txt: expected a 3x4 (or 4x4) projection matrix, found 3x3"),
    ],
)
def test_malformed_calibration(tmp_path: Path, name: str, text: str, needle: str) -> None:
    with pytest.raises(CalibrationError) as info:
        read_calibration(_calib_dir(tmp_path, name, text))
    assert needle in str(info.value)


def test_missing_required_and_folder(tmp_path: Path) -> None:
    (tmp_path / "calib").mkdir()
    with pytest.raises(CalibrationError, match="T_applanix_lidar.txt: required calibration file not found"):
        read_calibration(tmp_path / "calib")
    with pytest.raises(CalibrationError, match="nowhere: calibration folder not found"):
        read_calibration(tmp_path / "nowhere")
    with pytest.raises(CalibrationError, match="m.txt: calibration file not found"):
        read_matrix(tmp_path / "m.txt")


def test_check_rigid_orthonormalises_float32_rounding() -> None:
    T = make_pose(rot_z(0.7), [1.0, 2.0, 3.0]).astype(np.float32).astype(np.float64)
    out = check_rigid(T, "x")
    np.testing.assert_allclose(out[:3, :3].T @ out[:3, :3], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(out, T, atol=1e-6)
