"""Estimates as ``nav_msgs/Odometry`` in a bag, and back (``run-sequence --odometry-bag``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from hybrid.data.calib import Calibration
from hybrid.errors import DataError
from hybrid.ros import messages as m
from hybrid.ros.bag_files import BagReader, BagWriter
from hybrid.ros.config import RosConfig


class OdometryBagWriter:
    """Write estimates to a bag as ``nav_msgs/Odometry`` on ``ros.odometry_topic``.

    Each message: ``header.frame_id = ros.world_frame_id``, ``child_frame_id =
    ros.body_frame_id``, the body pose and its covariance in ROS order ``[x y z rx ry rz]`` in
    world axes (:func:`hybrid.ros.messages.ros_pose_covariance`); twist unknown (covariance -1).
    """

    def __init__(self, out: str | Path, ros: RosConfig | None = None, storage: str | None = None):
        self.ros = RosConfig() if ros is None else ros
        self._bag = BagWriter(Path(out), storage).__enter__()

    def write(self, t_us: int, T_w_b: np.ndarray, cov_rot_trans_body: np.ndarray) -> None:
        self._bag.write(self.ros.odometry_topic, m.ODOMETRY_TYPE, t_us,
                        m.odometry_message(self._bag.store, t_us, T_w_b, cov_rot_trans_body,
                                           self.ros.world_frame_id, self.ros.body_frame_id))

    def close(self) -> None:
        self._bag.__exit__(None, None, None)

    def __enter__(self) -> "OdometryBagWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_odometry_bag(bag: str | Path, ros: RosConfig | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``nav_msgs/Odometry`` of ``ros.odometry_topic`` -> (t_us (N,), T_w_b (N, 4, 4), ROS-order
    covariances (N, 6, 6))."""
    ros = RosConfig() if ros is None else ros
    reader = BagReader(bag)
    try:
        rows = [m.odometry_from_message(msg) for _, _, msg in reader.messages({ros.odometry_topic})]
    finally:
        reader.close()
    if not rows:
        raise DataError(f"{reader.path}: no messages on {ros.odometry_topic}")
    return (np.array([r[0] for r in rows], np.int64), np.stack([r[1] for r in rows]),
            np.stack([r[2] for r in rows]))


def write_run_odometry(run_dir: str | Path, calib: Calibration, out: str | Path,
                       ros: RosConfig | None = None, name: str = "smoothed",
                       storage: str | None = None) -> int:
    """The ``name`` trajectory of a ``run-sequence`` output folder as an Odometry bag.

    Reads ``trajectories/<name>_cov.csv`` (t_us + body-frame ``[rot, trans]`` covariance) and the
    radar-frame TUM file of the same run (``<name>_radar.tum`` or ``<name>.tum``); the body pose
    is ``T_w_radar @ inv(T_applanix_radar)``. Returns the number of messages written.

    Raises:
        DataError: missing files, stamps that do not match.
    """
    from hybrid.geometry import inverse
    from hybrid.trajectory import read_tum

    traj_dir = Path(run_dir) / "trajectories"
    cov_csv = traj_dir / f"{name}_cov.csv"
    tum = next((p for p in (traj_dir / f"{name}_radar.tum", traj_dir / f"{name}.tum") if p.is_file()),
               None)
    if tum is None or not cov_csv.is_file():
        raise DataError(f"{traj_dir}: no {name} trajectory with covariances ({cov_csv.name} and "
                        f"{name}_radar.tum / {name}.tum)")
    rows = np.loadtxt(cov_csv, delimiter=",", skiprows=1, ndmin=2)
    t_cov = rows[:, 0].astype(np.int64)
    traj = read_tum(tum)
    # TUM keeps seconds to the µs; match each covariance row to its pose within 1 µs.
    idx = np.clip(np.searchsorted(traj.t_us, t_cov), 0, len(traj.t_us) - 1)
    near = np.where(np.abs(traj.t_us[np.maximum(idx - 1, 0)] - t_cov) < np.abs(traj.t_us[idx] - t_cov),
                    np.maximum(idx - 1, 0), idx)
    if np.any(np.abs(traj.t_us[near] - t_cov) > 1):
        raise DataError(f"{cov_csv}: covariance stamps do not match the poses of {tum.name}")
    T_radar_applanix = inverse(calib.T_applanix_radar)
    with OdometryBagWriter(out, ros, storage) as bag:
        for t, k, c in zip(t_cov, near, rows[:, 1:].reshape(-1, 6, 6)):
            bag.write(int(t), traj.T_world_sensor[k] @ T_radar_applanix, c)
    return len(t_cov)
