"""Tests of hybrid/trajectory.py: the Trajectory record and the Boreas/TUM/KITTI formats."""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from hybrid.errors import DataError, SyncError
from hybrid.geometry import inverse, make_pose, rot_x, rot_y, rot_z, so3_exp
from hybrid.trajectory import (Trajectory, as_text, read_boreas_odometry, read_kitti, read_tum,
                               write_boreas_odometry, write_kitti, write_tum)

PRED = Path("/work/shared/boreas-demo/pred/3d/boreas-2021-08-05-13-34.txt")


def _random_traj(n: int = 25, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    t_us = 1628184886518266 + np.cumsum(rng.integers(1, 300_000, n))
    R = so3_exp(rng.normal(0, 1.5, (n, 3)))
    return Trajectory(t_us, make_pose(R, rng.normal(0, 1e3, (n, 3)) + [623425.0, 4848821.0, 150.0]))


def test_validation_and_immutability() -> None:
    with pytest.raises(ValueError, match=r"expected shape \(2, 4, 4\), got \(3, 4, 4\)"):
        Trajectory(np.array([1, 2]), np.tile(np.eye(4), (3, 1, 1)))
    with pytest.raises(SyncError, match="index 2 has 2 us after 3 us"):
        Trajectory(np.array([1, 3, 2]), np.tile(np.eye(4), (3, 1, 1)))
    traj = _random_traj(3)
    with pytest.raises(ValueError, match="read-only"):
        traj.T_world_sensor[0, 0, 0] = 2.0


def test_positions_path_length_relative_poses() -> None:
    # A 10 m square driven with the heading along the path.
    T = np.stack([make_pose(rot_z(k * np.pi / 2), p) for k, p in
                  enumerate([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0], [0, 0, 0]])])
    traj = Trajectory(np.arange(5) * 100_000, T)
    assert traj.path_length_m() == pytest.approx(40.0)
    np.testing.assert_array_equal(traj.positions[1], [10, 0, 0])
    rel = traj.relative_poses()
    assert rel.shape == (4, 4, 4)
    for k in range(4):  # each step: 10 m forward in the earlier frame, then turn left 90 deg
        np.testing.assert_allclose(rel[k], make_pose(rot_z(np.pi / 2), [10, 0, 0]), atol=1e-12)


def test_path_length_invariant_under_se3() -> None:
    traj = _random_traj()
    moved = traj.transformed(make_pose(rot_x(0.4) @ rot_z(2.0), [5.0, -3.0, 100.0]))
    assert moved.path_length_m() == pytest.approx(traj.path_length_m(), rel=1e-12)
    np.testing.assert_allclose(moved.relative_poses(), traj.relative_poses(), atol=1e-9)


@pytest.mark.parametrize("fmt", ["boreas", "tum", "kitti"])
def test_round_trip_stream_and_file(tmp_path: Path, fmt: str) -> None:
    traj = _random_traj()
    writer, reader = {"boreas": (write_boreas_odometry, read_boreas_odometry),
                      "tum": (write_tum, read_tum),
                      "kitti": (write_kitti, lambda s: read_kitti(s, traj.t_us))}[fmt]
    buf = io.StringIO()
    writer(buf, traj)
    buf.seek(0)
    back = reader(buf)
    np.testing.assert_array_equal(back.t_us, traj.t_us)
    # The Boreas format stores the inverse (|t| ~ 5e6 m): double inversion costs ~1e-8 m.
    np.testing.assert_allclose(back.T_world_sensor, traj.T_world_sensor, rtol=0, atol=1e-7)
    np.testing.assert_allclose(back.T_world_sensor[:, :3, :3], traj.T_world_sensor[:, :3, :3], atol=1e-14)
    path = tmp_path / f"traj.{fmt}.txt"
    writer(path, traj)
    assert path.read_text() == buf.getvalue()
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # atomic: no temp left
    np.testing.assert_allclose(reader(path).T_world_sensor, traj.T_world_sensor, atol=1e-7)


def test_kitti_round_trip_is_exact() -> None:
    traj = _random_traj()
    back = read_kitti(io.StringIO(as_text(write_kitti, traj)), traj.t_us)
    np.testing.assert_array_equal(back.T_world_sensor, traj.T_world_sensor)


def test_boreas_file_holds_inverse_pose() -> None:
    T_world_sensor = make_pose(rot_z(np.pi / 2), [623425.0, 4848821.0, 150.0])
    line = as_text(write_boreas_odometry, Trajectory(np.array([1628184886518266]), T_world_sensor[None]))
    values = np.array(line.split()[1:], dtype=float).reshape(3, 4)
    np.testing.assert_allclose(values, inverse(T_world_sensor)[:3], atol=1e-9)
    # T_sensor_world translation = -R^T t = (-4848821, 623425, -150)
    np.testing.assert_allclose(values[:, 3], [-4848821.0, 623425.0, -150.0], atol=1e-9)


def test_real_prediction_is_in_enu() -> None:
    """The pyboreas file has ~4.5e6 translations; read back, positions are ENU (UTM zone 17)."""
    raw = np.array(PRED.read_text().splitlines()[0].split()[1:], dtype=float)
    assert abs(raw[3]) > 4e6
    traj = read_boreas_odometry(PRED)
    assert len(traj) == 10790 and traj.t_us[0] == 1628184886518266
    np.testing.assert_allclose(traj.positions[0], [623425.5, 4848821.1, 153.6], atol=0.5)
    assert 8000 < traj.path_length_m() < 9500


def test_tum_quaternion_convention() -> None:
    traj = Trajectory(np.array([1_500_000]), make_pose(rot_z(np.pi / 2), [1.0, 2.0, 3.0])[None])
    fields = as_text(write_tum, traj).split()
    assert fields[0] == "1.500000"
    np.testing.assert_allclose(np.array(fields[4:], dtype=float), [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-15)


@pytest.mark.parametrize("R", [rot_x(np.pi - 1e-3), rot_y(np.pi - 1e-3), rot_z(np.pi - 1e-3), rot_x(np.pi)])
def test_tum_rotations_near_pi(R: np.ndarray) -> None:
    traj = Trajectory(np.array([0, 1]), np.stack([make_pose(R, [0, 0, 0]), np.eye(4)]))
    back = read_tum(io.StringIO(as_text(write_tum, traj)))
    np.testing.assert_allclose(back.T_world_sensor, traj.T_world_sensor, atol=1e-12)


_BOREAS = "1000 1 0 0 0 0 1 0 0 0 0 1 0"
_TUM = "0.001 0 0 0 0 0 0 1"
_KITTI = "1 0 0 0 0 1 0 0 0 0 1 0"


@pytest.mark.parametrize(
    ("reader", "lines", "exc", "needle"),
    [
        (read_boreas_odometry, [_BOREAS, "2000 1 0 0"], DataError, ":2: Boreas odometry line needs 13 values, found 4"),
        (read_boreas_odometry, [_BOREAS.replace(" 0 1 0 0 0", " 0 x 0 0 0")], DataError, ":1: non-numeric value 'x'"),
        (read_boreas_odometry, [_BOREAS.replace("1000", "1000.5")], DataError, ":1: stamp must be a non-negative integer"),
        (read_boreas_odometry, [_BOREAS, "", _BOREAS], SyncError, ":3: stamp 1000 us not after 1000 us"),
        (read_boreas_odometry, [_BOREAS.replace(" 0 0 1 0", " 0 0 nan 0")], DataError, ":1: non-finite value 'nan'"),
        (read_boreas_odometry, [], DataError, "holds no poses"),
        (read_tum, [_TUM, "0.002 0 0 0 0 0 0"], DataError, ":2: TUM line needs 8 values, found 7"),
        (read_tum, ["0.001 0 0 0 0 0 0 0"], DataError, ":1: zero quaternion"),
        (read_tum, ["# t x y z qx qy qz qw", _TUM, _TUM.replace("0.001", "0.0005")], SyncError,
         ":3: stamp 500 us not after 1000 us"),
        (read_kitti, [_KITTI, _KITTI + " 1"], DataError, ":2: KITTI line needs 12 values, found 13"),
    ],
)
def test_malformed(tmp_path: Path, reader, lines: list[str], exc: type, needle: str) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "bad_traj.txt"
    path.write_text("\n".join(lines) + ("\n" if lines else ""))
    with pytest.raises(exc) as info:
        reader(path)
    assert info.type is exc
    assert "bad_traj.txt" in str(info.value) and needle in str(info.value)


def test_missing_file_and_stamp_count(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="nope.txt: trajectory file not found"):
        read_boreas_odometry(tmp_path / "nope.txt")
    with pytest.raises(DataError, match="2 KITTI poses but 3 stamps given"):
        read_kitti(io.StringIO(_KITTI + "\n" + _KITTI + "\n"), np.array([0, 1, 2]))


def test_kitti_default_stamps_and_orthonormalisation() -> None:
    R = rot_z(0.3) @ rot_x(0.2)
    rounded = np.round(np.hstack([R, [[1.0], [2.0], [3.0]]]), 4)  # 4 decimals: not orthonormal
    traj = read_kitti(io.StringIO(" ".join(map(str, rounded.ravel())) + "\n" + _KITTI + "\n"))
    np.testing.assert_array_equal(traj.t_us, [0, 1])
    Rb = traj.T_world_sensor[0, :3, :3]
    np.testing.assert_allclose(Rb.T @ Rb, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(Rb, R, atol=1e-4)


# --- the frame a file declares ----------------------------------------------------------------

def test_tum_frame_header_round_trip_stream_and_file(tmp_path: Path) -> None:
    from hybrid.trajectory import read_frame, write_tum

    traj = _random_traj(7)
    text = as_text(write_tum, traj, frame="applanix")
    assert text.splitlines()[0] == "# frame: applanix"
    stream = io.StringIO(text)
    assert read_frame(stream) == "applanix"
    back = read_tum(stream)  # read_frame leaves the stream where it was
    np.testing.assert_array_equal(back.t_us, traj.t_us)
    np.testing.assert_allclose(back.T_world_sensor, traj.T_world_sensor, atol=1e-12)
    path = tmp_path / "x.tum"
    write_tum(path, traj, frame="radar")
    assert read_frame(path) == "radar"
    assert read_frame(io.StringIO(as_text(write_tum, traj))) is None


def test_boreas_frame_in_the_file_name(tmp_path: Path) -> None:
    from hybrid.trajectory import boreas_file_name, read_frame, read_trajectory, write_trajectory_files

    traj = _random_traj(5)
    txt, tum = write_trajectory_files(tmp_path, "smoothed", traj, "radar")
    assert (txt.name, tum.name) == ("smoothed_radar.txt", "smoothed_radar.tum")
    assert txt.read_text().splitlines()[0].split()[0] == str(traj.t_us[0])  # no header: pyboreas reads it
    assert read_frame(txt) == read_frame(tum) == "radar"
    for path in (txt, tum):
        np.testing.assert_allclose(read_trajectory(path).T_world_sensor, traj.T_world_sensor, atol=1e-9)
    assert boreas_file_name("boreas-2021-08-05-13-34_icp", "applanix") == "boreas-2021-08-05-13-34_icp_applanix.txt"
    plain = tmp_path / "boreas-2021-08-05-13-34.txt"
    write_boreas_odometry(plain, traj)
    assert read_frame(plain) is None


def test_frame_errors(tmp_path: Path) -> None:
    from hybrid.trajectory import boreas_file_name, read_frame, write_tum

    traj = _random_traj(3)
    with pytest.raises(DataError, match="unknown frame 'enu'; expected one of radar, applanix, lidar, camera"):
        write_tum(io.StringIO(), traj, frame="enu")
    with pytest.raises(DataError, match="unknown frame 'body'"):
        boreas_file_name("x", "body")
    bad = tmp_path / "x.tum"
    bad.write_text("# frame: sonar\n" + as_text(write_tum, traj))
    with pytest.raises(DataError, match=r"x.tum: unknown frame 'sonar'"):
        read_frame(bad)
    clash = tmp_path / "smoothed_applanix.tum"
    write_tum(clash, traj, frame="radar")
    with pytest.raises(DataError, match="header says frame 'radar' but the file name says 'applanix'"):
        read_frame(clash)
