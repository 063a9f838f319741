"""Calibration and real trajectories for the simulator, from the shipped Boreas demo files.

``hybrid/assets/boreas_demo/`` holds a copy of the few small files of the Boreas devkit test
fixtures (BSD licence, ``LICENSE.pyboreas`` beside them) that the simulator needs, so that a
pip-installed package works without ``shared/boreas-demo``:

* ``boreas-objects-v1/calib/{T_radar_lidar,T_camera_lidar,P_camera}.txt`` — real extrinsics and
  the rectified projection of the 2448x2048 camera;
* ``<seq>/calib/T_applanix_lidar.txt`` and ``<seq>/applanix/lidar_poses.csv`` of the two demo
  drives, the latter decimated to every second row (~4.8 Hz; rows copied byte for byte).

The full demo tree (``shared/boreas-demo``, layout ``gt/<seq>/...``, which also has the 10 Hz
lidar poses) is used instead when a ``demo_root`` is passed.

Radar poses are not used for the motion: the demo drives' ``T_radar_lidar`` is not published and
the objects-v1 one does not fit their lidar mounting.
"""
from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from hybrid.constants import CAMERA_NATIVE_WH
from hybrid.data.calib import Calibration, DEFAULT_T_APPLANIX_IMU, check_rigid, read_matrix
from hybrid.data.poses import read_pose_csv
from hybrid.errors import DataError, SimulationError
from hybrid.geometry import inverse

ASSET_DIR = Path(__file__).resolve().parent.parent / "assets" / "boreas_demo"
OBJECTS_CALIB = "boreas-objects-v1"
DEMO_SEQUENCES = ("boreas-2021-08-05-13-34", "boreas-2021-09-02-11-42")


def _seq_dir(root: Path, seq_name: str) -> Path:
    """``root/gt/<seq>`` (shared/boreas-demo layout) or ``root/<seq>`` (shipped assets)."""
    for cand in (root / "gt" / seq_name, root / seq_name):
        if cand.is_dir():
            return cand
    known = sorted(p.name for p in (root / "gt" if (root / "gt").is_dir() else root).iterdir()
                   if p.is_dir() and p.name.startswith("boreas-")) if root.is_dir() else []
    raise SimulationError(f"boreas-demo: sequence {seq_name!r} not found under {root}; "
                          f"available: {', '.join(known) or 'none'}")


def _rigid(path: Path) -> np.ndarray:
    return check_rigid(read_matrix(path, (4, 4)), str(path))


def sim_calibration(camera_w: int, camera_h: int, demo_root: str | Path | None = None
                    ) -> tuple[Calibration, np.ndarray]:
    """The simulated car's calibration and the camera intrinsics scaled to ``camera_w x camera_h``.

    Extrinsics are the real, mutually consistent Boreas set of boreas-objects-v1
    (``T_applanix_lidar``, ``T_radar_lidar``, ``T_camera_lidar``): radar x and the camera's
    optical axis point forward. (The 2021-08-05 drive's own ``T_applanix_lidar`` belongs to a
    lidar mounted 47 deg differently; combined with the objects-v1 radar/camera extrinsics it
    would aim the radar and camera 45 deg to the right.) ``P_camera`` is scaled from the
    native 2448x2048 image: rows 0 and 1 by ``camera_w / 2448`` and ``camera_h / 2048``.
    ``T_applanix_imu`` is the reader's default raw IMU frame (x back, y left, z down).

    Returns:
        ``(calib, K_scaled)`` with ``calib.P_camera`` already scaled and ``K_scaled`` (3, 3) [px].
    """
    if camera_w <= 0 or camera_h <= 0:
        raise SimulationError(f"sim_calibration: camera size must be positive, got {camera_w}x{camera_h} px")
    root = ASSET_DIR if demo_root is None else Path(demo_root)
    obj = _seq_dir(root, OBJECTS_CALIB) / "calib"
    P = read_matrix(obj / "P_camera.txt", shape=None)[:3]
    native_w, native_h = CAMERA_NATIVE_WH
    scale = np.diag([camera_w / native_w, camera_h / native_h, 1.0])
    # Pixel coordinates scale with the image; the half-pixel shift of the centre is below
    # 0.1 px at these sizes and Boreas' own downscaled loaders ignore it too.
    P_scaled = scale @ P
    calib = Calibration(
        T_applanix_lidar=_rigid(obj / "T_applanix_lidar.txt"),
        T_radar_lidar=_rigid(obj / "T_radar_lidar.txt"),
        T_camera_lidar=_rigid(obj / "T_camera_lidar.txt"),
        P_camera=P_scaled,
        T_applanix_imu=DEFAULT_T_APPLANIX_IMU,
    )
    return calib, P_scaled[:, :3].copy()


def demo_applanix_poses(seq_name: str, demo_root: str | Path | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Real ``T_enu_applanix`` of a demo drive: stamps (N,) int64 [us] and poses (N, 4, 4).

    Lidar poses mapped to the Applanix frame with the drive's own ``T_applanix_lidar``. Read
    once per process (cached); the returned arrays are fresh copies.
    """
    root = ASSET_DIR if demo_root is None else Path(demo_root)
    t_us, T = _demo_applanix_poses_cached(seq_name, str(root.resolve()))
    return t_us.copy(), T.copy()


@functools.lru_cache(maxsize=4)
def _demo_applanix_poses_cached(seq_name: str, root: str) -> tuple[np.ndarray, np.ndarray]:
    seq = _seq_dir(Path(root), seq_name)
    T_applanix_lidar = _rigid(seq / "calib" / "T_applanix_lidar.txt")
    try:
        table = read_pose_csv(seq / "applanix" / "lidar_poses.csv")
    except DataError as err:
        raise SimulationError(f"boreas-demo:{seq_name}: cannot read its ground truth: {err}") from err
    # T_enu_applanix = T_enu_lidar @ inv(T_applanix_lidar)
    return np.array(table.t_us), table.T_enu_sensor @ inverse(T_applanix_lidar)
