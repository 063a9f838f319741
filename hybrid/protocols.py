"""The two odometry protocols of the Boreas devkit (pyboreas ``eval/odometry.py``), by name, and
their ground truth.

* ``"2d"`` (:attr:`Protocol.RADAR_2D`, the radar leaderboard's): radar frame at the stamps of
  ``applanix/radar_poses.csv``, segments every 4 frames (4 Hz: 1 s). The ground truth is
  flattened as pyboreas loads it (z = 0; Boreas roll and pitch rounded to the nearest multiple
  of pi). pyboreas leaves the prediction as it is: a planar radar method's output is planar
  already, but a trajectory with true roll and pitch then scores 0.65-1.5 % against itself. The
  project's 2D prediction is therefore flattened the same way (as radar leaderboard entries are),
  here and in the files written for the protocol; flattening is idempotent.
* ``"3d"`` (:attr:`Protocol.APPLANIX_3D`): Applanix frame at the stamps of
  ``applanix/lidar_poses.csv``, ``T_enu_applanix = T_enu_lidar @ inv(T_applanix_lidar)``,
  cropped as pyboreas does to the camera span (first lidar stamp >= the first camera stamp, up
  to, excluding, the first lidar stamp >= the last camera stamp), segments every 10 frames.
"""
from __future__ import annotations

from enum import Enum
from pathlib import Path

import numpy as np

from hybrid.data.calib import check_rigid, read_calibration, read_matrix
from hybrid.data.fileio import as_path
from hybrid.data.poses import read_pose_csv
from hybrid.errors import DataError, SyncError
from hybrid.geometry import boreas_angles, boreas_rotation, inverse, make_pose
from hybrid.trajectory import Trajectory


class Protocol(str, Enum):
    """The Boreas devkit's odometry protocols (module docstring)."""

    RADAR_2D = "2d"
    APPLANIX_3D = "3d"

    @property
    def frame(self) -> str:
        """The sensor frame the protocol evaluates (a :data:`hybrid.trajectory.FRAMES` name)."""
        return "radar" if self is Protocol.RADAR_2D else "applanix"

    @property
    def step(self) -> int:
        """Frames between segment starts: 1 s at the protocol's stamp rate."""
        return KITTI_STEP_2D if self is Protocol.RADAR_2D else KITTI_STEP_3D

    @property
    def key(self) -> str:
        """The protocol's key in metrics.json: ``kitti_2d`` / ``kitti_3d``."""
        return f"kitti_{self.value}"


KITTI_STEP_3D = 10  # first frame every 10 frames (10 Hz lidar: 1 s)
KITTI_STEP_2D = 4  # first frame every 4 frames (4 Hz radar: 1 s)


def as_protocol(value: Protocol | str | int) -> Protocol:
    """``"2d"``/``"3d"`` (or the devkit's ``dim`` 2/3) -> :class:`Protocol`."""
    if isinstance(value, Protocol):
        return value
    text = f"{value}d" if isinstance(value, int) else str(value).lower()
    try:
        return Protocol(text)
    except ValueError as err:
        raise ValueError(f"unknown odometry protocol {value!r}; expected '2d' or '3d'") from err


PROTOCOL_SETTINGS = {
    Protocol.RADAR_2D: "radar frame at applanix/radar_poses.csv stamps, ground truth and "
                       "prediction flattened to SE(2), segments every 4 frames",
    Protocol.APPLANIX_3D: "Applanix frame at applanix/lidar_poses.csv stamps inside the camera "
                          "span, segments every 10 frames",
}


def flatten_2d(T_world_sensor: np.ndarray) -> np.ndarray:
    """pyboreas' dim=2 flattening: z = 0, Boreas roll/pitch rounded to multiples of pi. (N,4,4)."""
    rph = boreas_angles(T_world_sensor[:, :3, :3])
    roll = np.round(rph[:, 0] / np.pi) * np.pi
    pitch = np.round(rph[:, 1] / np.pi) * np.pi
    t = T_world_sensor[:, :3, 3].copy()
    t[:, 2] = 0.0
    return make_pose(boreas_rotation(roll, pitch, rph[:, 2]), t)


def ground_truth_files(sequence_dir: str | Path, protocol: Protocol | str | int) -> list[Path]:
    """The pose files the protocol's ground truth is read from (some may be missing)."""
    seq, protocol = as_path(sequence_dir), as_protocol(protocol)
    if protocol is Protocol.RADAR_2D:
        return [seq / "applanix/radar_poses.csv"]
    return [seq / "applanix/lidar_poses.csv", seq / "calib/T_applanix_lidar.txt",
            seq / "applanix/camera_poses.csv"]


def has_ground_truth(sequence_dir: str | Path, protocol: Protocol | str | int) -> bool:
    """Whether the sequence folder holds the protocol's ground truth."""
    if as_protocol(protocol) is Protocol.APPLANIX_3D:
        seq = as_path(sequence_dir)
        return (seq / "applanix/lidar_poses.csv").is_file() or (seq / "applanix/radar_poses.csv").is_file()
    return all(f.is_file() for f in ground_truth_files(sequence_dir, protocol))


def load_ground_truth(sequence_dir: str | Path,
                      protocol: Protocol | str | int = Protocol.APPLANIX_3D) -> Trajectory:
    """Ground truth of a Boreas sequence folder under a protocol, loaded the pyboreas way.

    * ``"3d"``: ``applanix/lidar_poses.csv`` in the Applanix frame,
      ``T_enu_applanix = T_enu_lidar @ inv(T_applanix_lidar)`` (``calib/T_applanix_lidar.txt``),
      cropped to the camera span as pyboreas crops it: from the first lidar stamp >= the first
      ``applanix/camera_poses.csv`` stamp up to, excluding, the first lidar stamp >= its last
      (no crop without that file). A folder without lidar poses but with radar poses falls back
      to ``T_enu_radar @ inv(T_applanix_radar)`` (same crop).
    * ``"2d"``: ``applanix/radar_poses.csv`` flattened (:func:`flatten_2d`), radar frame, no crop.

    Raises:
        DataError: missing pose files (and the errors of the pose/calibration readers).
    """
    seq, protocol = as_path(sequence_dir), as_protocol(protocol)
    lidar_csv, radar_csv = seq / "applanix/lidar_poses.csv", seq / "applanix/radar_poses.csv"
    camera_csv = seq / "applanix/camera_poses.csv"
    if protocol is Protocol.RADAR_2D:
        if not radar_csv.is_file():
            raise DataError(f"{radar_csv}: radar poses needed for the 2d ground truth not found")
        table = read_pose_csv(radar_csv)
        return Trajectory(table.t_us, flatten_2d(table.T_enu_sensor))
    if lidar_csv.is_file():
        table = read_pose_csv(lidar_csv)
        calib_txt = seq / "calib/T_applanix_lidar.txt"
        T_applanix_sensor = check_rigid(read_matrix(calib_txt, (4, 4)), str(calib_txt))
    elif radar_csv.is_file():
        table = read_pose_csv(radar_csv)
        T_applanix_sensor = read_calibration(seq / "calib").T_applanix_radar
    else:
        raise DataError(
            f"{seq}: no applanix/lidar_poses.csv or applanix/radar_poses.csv for the 3d ground truth")
    traj = Trajectory(table.t_us, table.T_enu_sensor @ inverse(T_applanix_sensor))
    if camera_csv.is_file():
        cam = read_pose_csv(camera_csv)
        i0, i1 = np.searchsorted(traj.t_us, [cam.t_us[0], cam.t_us[-1]], side="left")
        if i1 - i0 < 2:
            raise SyncError(f"{seq}: fewer than 2 ground-truth poses inside the camera time span")
        traj = traj[int(i0):int(i1)]
    return traj


def in_protocol_frame(pred: Trajectory, pred_frame: str, protocol: Protocol | str | int,
                      T_applanix_radar: np.ndarray | None = None) -> Trajectory:
    """The prediction in the protocol's frame: as it is when already there; otherwise through the
    radar extrinsic, ``T_w_applanix = T_w_radar @ inv(T_applanix_radar)`` (radar -> ``"3d"``) or
    ``T_w_radar = T_w_applanix @ T_applanix_radar`` (applanix -> ``"2d"``).

    Raises:
        DataError: any other frame pair (or the radar extrinsic missing for the conversion).
    """
    protocol = as_protocol(protocol)
    if pred_frame == protocol.frame:
        return pred
    if T_applanix_radar is not None and {pred_frame, protocol.frame} == {"radar", "applanix"}:
        T_a_r = np.asarray(T_applanix_radar, dtype=np.float64)
        T_sensor_target = inverse(T_a_r) if pred_frame == "radar" else T_a_r
        return Trajectory(pred.t_us, pred.T_world_sensor @ T_sensor_target)
    raise DataError(f"a {pred_frame}-frame trajectory cannot be evaluated under protocol "
                    f"{protocol.value}, which needs the {protocol.frame} frame")
