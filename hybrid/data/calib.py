"""Boreas calibration files (``<sequence>/calib/*.txt``) and the :class:`Calibration` record.

Files are whitespace-separated matrices, one row per line (DESIGN §4):

==========================  =========  =========================================================
file                        shape      meaning
==========================  =========  =========================================================
``T_applanix_lidar.txt``    4x4        lidar -> Applanix (body) frame. **Required.**
``T_radar_lidar.txt``       4x4        lidar -> radar frame. Optional.
``T_camera_lidar.txt``      4x4        lidar -> camera frame. Optional.
``P_camera.txt``            3x4/4x4    rectified projection; a stored 4x4 keeps its top 3x4.
                                       Optional.
``T_applanix_imu.txt``      4x4        raw IMU body frame -> Applanix frame. Optional (not part
                                       of Boreas; the simulator may write it).
==========================  =========  =========================================================

Missing optional files default sensibly, never silently (a logged warning, and the names are
listed in :attr:`Calibration.defaulted`):

* ``T_radar_lidar`` / ``T_camera_lidar``: if the sequence folder (the parent of ``calib_dir``) has
  ``applanix/lidar_poses.csv`` and ``applanix/{radar,camera}_poses.csv``, the extrinsic is
  *estimated from those ground-truth poses* (:func:`estimate_extrinsic`; on boreas-demo it agrees
  to ~1 mm / 0.05 deg across the sequence). Otherwise the radar/camera are assumed mounted on the
  vehicle as in the devkit's real calibration ``boreas-objects-v1/calib`` (``DEFAULT_T_APPLANIX_RADAR``
  and ``DEFAULT_T_APPLANIX_CAMERA`` below), and the lidar extrinsic is composed with them. Boreas'
  lidar mounting changed between sequences, so defaulting ``T_radar_lidar`` itself would be wrong
  (mixing the objects-v1 ``T_radar_lidar`` with a 2021 ``T_applanix_lidar`` mis-yaws the radar by
  ~50 deg).
* ``P_camera``: the devkit's ``boreas-objects-v1`` projection. ``T_applanix_imu``: see below.

**IMU frame and handedness.** DESIGN §4 describes the raw IMU body frame (``imu_raw.csv``) as
"x back, y left, z up", but that triple is *left-handed* (back x left = down) and cannot be a
rotation of the right-handed Applanix frame (x right, y forward, z up). The default used here is
the right-handed frame x back, y left, **z down**::

    T_applanix_imu = [[ 0, -1,  0, 0],     # imu x (back)  = -applanix y
                      [-1,  0,  0, 0],     # imu y (left)  = -applanix x
                      [ 0,  0, -1, 0],     # imu z (down)  = -applanix z
                      [ 0,  0,  0, 1]]

with zero lever arm (the Boreas IMU-to-Applanix translation is not published).

Rigid transforms are checked on read (bottom row ``[0, 0, 0, 1]``, ``|R^T R - I| <`` 1e-4,
``det R`` within 1e-4 of +1) and then re-orthonormalised (SVD) so that the exact inverse of
:func:`hybrid.geometry.inverse` applies; real Boreas files are float32-rounded (~1e-7 off).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybrid.data.fileio import as_path
from hybrid.data.poses import PoseTable, read_pose_csv, write_text_atomic
from hybrid.errors import CalibrationError
from hybrid.geometry import inverse, make_pose, orthonormalize

log = logging.getLogger(__name__)

RIGID_TOL = 1e-4  # max |R^T R - I| entry and |det R - 1| accepted for a rigid transform

# Real Boreas calibration (pyboreas test fixture boreas-objects-v1/calib). Only the vehicle-fixed
# radar and camera mountings derived from it are used as defaults (see the module docstring).
_OBJECTS_T_APPLANIX_LIDAR = np.array([
    [0.0, -1.0, 0.0, 0.0],
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.45],
    [0.0, 0.0, 0.0, 1.0],
])
_OBJECTS_T_RADAR_LIDAR = np.array([
    [9.992278543886063957e-01, 3.928988437170594095e-02, 0.0, 0.0],
    [3.928988437170594095e-02, -9.992278543886063957e-01, 0.0, 0.0],
    [0.0, 0.0, -1.0, 2.099999999999999922e-01],
    [0.0, 0.0, 0.0, 1.0],
])
_OBJECTS_T_CAMERA_LIDAR = np.array([
    [3.56e-02, -9.993e-01, -9.3e-03, -7.48e-02],
    [-1.8e-02, 8.6e-03, -9.998e-01, -3.316e-01],
    [9.992e-01, 3.57e-02, -1.76e-02, -9.009e-01],
    [0.0, 0.0, 0.0, 1.0],
])
# Radar (x forward, y right, z down) and camera (x right, y down, z forward) -> Applanix, as
# mounted in boreas-objects-v1 (the 4-decimal camera rotation is re-orthonormalised first).
DEFAULT_T_APPLANIX_RADAR = _OBJECTS_T_APPLANIX_LIDAR @ inverse(_OBJECTS_T_RADAR_LIDAR)
_T = _OBJECTS_T_CAMERA_LIDAR.copy()
_T[:3, :3] = orthonormalize(_T[:3, :3])
DEFAULT_T_APPLANIX_CAMERA = _OBJECTS_T_APPLANIX_LIDAR @ inverse(_T)
del _T
DEFAULT_P_CAMERA = np.array([
    [1460.98, 0.0, 1230.0, 0.0],
    [0.0, 1460.93, 1035.08, 0.0],
    [0.0, 0.0, 1.0, 0.0],
])
# Raw IMU frame x back, y left, z down (right-handed; see the module docstring).
DEFAULT_T_APPLANIX_IMU = np.array([
    [0.0, -1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, -1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
])

_MATRIX_NAMES = ("T_applanix_lidar", "T_radar_lidar", "T_camera_lidar", "P_camera", "T_applanix_imu")
_RIGID = ("T_applanix_lidar", "T_radar_lidar", "T_camera_lidar", "T_applanix_imu")
# Sensor pose CSV (relative to the sequence folder) from which an extrinsic can be estimated.
_POSES_FOR = {"T_radar_lidar": "applanix/radar_poses.csv", "T_camera_lidar": "applanix/camera_poses.csv"}
_LIDAR_POSES = "applanix/lidar_poses.csv"


def read_matrix(path: str | Path, shape: tuple[int, int] | None = (4, 4)) -> np.ndarray:
    """Read a whitespace-separated matrix file.

    Args:
        path: the file (one matrix row per non-blank line).
        shape: the expected ``(rows, cols)``; ``None`` accepts any rectangular matrix.

    Returns:
        (rows, cols) float64 array.

    Raises:
        CalibrationError: missing/unreadable file, non-numeric or non-finite entry (names the
            1-based line), ragged rows, or a shape other than ``shape``.
    """
    path = as_path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise CalibrationError(f"{path}: calibration file not found") from err
    except (OSError, UnicodeDecodeError) as err:
        raise CalibrationError(f"{path}: cannot read calibration file: {err}") from err
    rows: list[list[float]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            row = [float(x) for x in line.split()]
        except ValueError as err:
            raise CalibrationError(f"{path}:{lineno}: non-numeric matrix entry in {line.strip()!r}") from err
        if not all(math.isfinite(x) for x in row):
            raise CalibrationError(f"{path}:{lineno}: non-finite matrix entry in {line.strip()!r}")
        if rows and len(row) != len(rows[0]):
            raise CalibrationError(
                f"{path}:{lineno}: ragged matrix; expected {len(rows[0])} columns, found {len(row)}"
            )
        rows.append(row)
    if not rows:
        raise CalibrationError(f"{path}: empty calibration file; expected a {shape} matrix")
    M = np.asarray(rows, dtype=np.float64)
    if shape is not None and M.shape != tuple(shape):
        raise CalibrationError(
            f"{path}: expected a {shape[0]}x{shape[1]} matrix, found {M.shape[0]}x{M.shape[1]}")
    return M


def write_matrix(path: str | Path, M: np.ndarray) -> None:
    """Write a 2-D matrix like Boreas does (``%.18e``, space-separated; exact round trip), atomically."""
    M = np.asarray(M, dtype=np.float64)
    if M.ndim != 2:
        raise CalibrationError(f"{path}: write_matrix expects a 2-D matrix, got shape {M.shape}")
    text = "".join(" ".join(f"{x:.18e}" for x in row) + "\n" for row in M)
    write_text_atomic(path, text)


def check_rigid(T: np.ndarray, where: str, tol: float = RIGID_TOL) -> np.ndarray:
    """Validate a 4x4 rigid transform and return it with its rotation re-orthonormalised.

    Raises:
        CalibrationError: wrong shape, bottom row not ``[0, 0, 0, 1]``, or rotation not orthonormal
            / not proper (``det`` -1), within ``tol``. ``where`` names the file in the message.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise CalibrationError(f"{where}: expected a 4x4 rigid transform, found shape {T.shape}")
    if np.max(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0])) > tol:
        raise CalibrationError(f"{where}: bottom row must be [0 0 0 1], found {T[3].tolist()}")
    R = T[:3, :3]
    orth_err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    det = float(np.linalg.det(R))
    if orth_err > tol or abs(det - 1.0) > tol:
        raise CalibrationError(
            f"{where}: rotation is not rigid: max|R^T R - I| = {orth_err:.3g}, det = {det:.6g} "
            f"(expected orthonormal with det +1 within {tol:g})"
        )
    out = T.copy()
    out[:3, :3] = orthonormalize(R)
    out[3] = [0.0, 0.0, 0.0, 1.0]
    return out


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Calibration:
    """Extrinsics and intrinsics of one sequence. ``T_a_b`` maps b-coordinates into a.

    Attributes:
        T_applanix_lidar: (4, 4) lidar -> Applanix/body frame.
        T_radar_lidar: (4, 4) lidar -> radar frame. ``None`` defaults to the objects-v1 radar
            mounting composed with ``T_applanix_lidar``.
        T_camera_lidar: (4, 4) lidar -> camera frame. ``None``: as for the radar.
        P_camera: (3, 4) rectified projection matrix [px] (a 4x4 keeps its top 3 rows).
            ``None``: the objects-v1 projection.
        T_applanix_imu: (4, 4) raw IMU body frame -> Applanix frame. ``None``: x back, y left,
            z down (see the module docstring).
        defaulted: names of the fields that were not given but defaulted (``None`` fields are
            appended automatically).
    """

    T_applanix_lidar: np.ndarray
    T_radar_lidar: np.ndarray | None = None
    T_camera_lidar: np.ndarray | None = None
    P_camera: np.ndarray | None = None
    T_applanix_imu: np.ndarray | None = None
    defaulted: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        defaulted = list(self.defaulted)
        T_al = np.asarray(self.T_applanix_lidar, dtype=np.float64)
        if T_al.shape != (4, 4):
            raise ValueError(f"Calibration.T_applanix_lidar: expected shape (4, 4), got {T_al.shape}")
        defaults = {
            "T_radar_lidar": inverse(DEFAULT_T_APPLANIX_RADAR) @ T_al,
            "T_camera_lidar": inverse(DEFAULT_T_APPLANIX_CAMERA) @ T_al,
            "P_camera": DEFAULT_P_CAMERA,
            "T_applanix_imu": DEFAULT_T_APPLANIX_IMU,
        }
        for name, value in defaults.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
                if name not in defaulted:
                    defaulted.append(name)
        for name in _RIGID:
            shape = np.shape(getattr(self, name))
            if shape != (4, 4):
                raise ValueError(f"Calibration.{name}: expected shape (4, 4), got {shape}")
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        P = np.asarray(self.P_camera, dtype=np.float64)
        if P.shape == (4, 4):
            P = P[:3]
        if P.shape != (3, 4):
            raise ValueError(f"Calibration.P_camera: expected shape (3, 4) or (4, 4), got {P.shape}")
        object.__setattr__(self, "P_camera", _readonly(P))
        object.__setattr__(self, "defaulted", tuple(defaulted))

    @property
    def K(self) -> np.ndarray:
        """(3, 3) camera intrinsics: the left 3x3 block of ``P_camera`` [px]."""
        return np.array(self.P_camera[:, :3])

    @property
    def T_applanix_radar(self) -> np.ndarray:
        """(4, 4) radar -> Applanix: ``T_applanix_lidar @ inv(T_radar_lidar)``."""
        return self.T_applanix_lidar @ inverse(self.T_radar_lidar)

    @property
    def T_applanix_camera(self) -> np.ndarray:
        """(4, 4) camera -> Applanix: ``T_applanix_lidar @ inv(T_camera_lidar)``."""
        return self.T_applanix_lidar @ inverse(self.T_camera_lidar)


def estimate_extrinsic(poses_lidar: PoseTable, poses_sensor: PoseTable, step: int = 10) -> np.ndarray:
    """Estimate ``T_sensor_lidar`` (4, 4) from two ground-truth pose tables of one sequence.

    Boreas derives every sensor's poses from one Applanix solution, so
    ``inv(T_enu_sensor(t)) @ T_enu_lidar(t)`` is constant; it is evaluated at every ``step``-th
    sensor stamp inside the lidar span (lidar poses interpolated there) and averaged (chordal
    mean of the rotations, mean of the translations).

    Raises:
        CalibrationError: if the two tables do not overlap in time.
    """
    inside = (poses_sensor.t_us >= poses_lidar.t_us[0]) & (poses_sensor.t_us <= poses_lidar.t_us[-1])
    idx = np.nonzero(inside)[0][::step]
    if idx.size == 0:
        raise CalibrationError(
            f"estimate_extrinsic: sensor poses "
            f"[{int(poses_sensor.t_us[0])}, {int(poses_sensor.t_us[-1])}] us "
            f"do not overlap lidar poses [{int(poses_lidar.t_us[0])}, {int(poses_lidar.t_us[-1])}] us"
        )
    T_enu_lidar = poses_lidar.interpolate(poses_sensor.t_us[idx])
    T_sensor_lidar = inverse(poses_sensor.T_enu_sensor[idx]) @ T_enu_lidar
    return make_pose(orthonormalize(T_sensor_lidar[:, :3, :3].mean(axis=0)),
                     T_sensor_lidar[:, :3, 3].mean(axis=0))


def _read_P_camera(path: Path) -> np.ndarray:
    P = read_matrix(path, shape=None)
    if P.shape == (4, 4):
        if np.max(np.abs(P[3] - [0.0, 0.0, 0.0, 1.0])) > RIGID_TOL:
            raise CalibrationError(f"{path}: a 4x4 P_camera must end in row [0 0 0 1], found {P[3].tolist()}")
        P = P[:3]
    if P.shape != (3, 4):
        raise CalibrationError(
            f"{path}: expected a 3x4 (or 4x4) projection matrix, found {P.shape[0]}x{P.shape[1]}")
    return P


def read_calibration(calib_dir: str | Path) -> Calibration:
    """Read ``calib_dir/*.txt`` into a :class:`Calibration`.

    ``T_applanix_lidar.txt`` is required; the other files default as the module docstring says
    (logged as a warning, and listed in ``Calibration.defaulted``). Rigid transforms are
    validated and re-orthonormalised.

    Raises:
        CalibrationError: missing folder or required file, wrong shape, non-numeric entry,
            non-rigid transform; the message names the file.
    """
    calib_dir = as_path(calib_dir)
    if not calib_dir.is_dir():
        raise CalibrationError(f"{calib_dir}: calibration folder not found")
    values: dict[str, np.ndarray | None] = {}
    notes: list[str] = []
    for name in _MATRIX_NAMES:
        path = calib_dir / f"{name}.txt"
        if path.is_file():
            if name == "P_camera":
                values[name] = _read_P_camera(path)
            else:
                values[name] = check_rigid(read_matrix(path, (4, 4)), str(path))
        elif name == "T_applanix_lidar":
            raise CalibrationError(f"{path}: required calibration file not found")
        else:
            values[name] = None
    seq_dir = calib_dir.parent
    estimated: list[str] = []
    for name, rel in _POSES_FOR.items():
        if values[name] is None and (seq_dir / rel).is_file() and (seq_dir / _LIDAR_POSES).is_file():
            values[name] = estimate_extrinsic(read_pose_csv(seq_dir / _LIDAR_POSES),
                                              read_pose_csv(seq_dir / rel))
            estimated.append(name)
            notes.append(f"{name} estimated from {rel}")
    calib = Calibration(**values, defaulted=tuple(estimated))
    if calib.defaulted:
        notes += [f"{n} = Boreas default" for n in calib.defaulted if n not in estimated]
        log.warning("%s: missing %s; %s", calib_dir, ", ".join(f"{n}.txt" for n in calib.defaulted),
                    "; ".join(notes))
    return calib


def write_calibration(calib_dir: str | Path, calib: Calibration) -> None:
    """Write every matrix of ``calib`` to ``calib_dir/<name>.txt`` (folder created if needed).

    ``P_camera`` is written as 3x4. All five files are written, defaulted or not, so that the
    folder is self-contained and reads back without defaults.
    """
    calib_dir = Path(calib_dir)
    calib_dir.mkdir(parents=True, exist_ok=True)
    for name in _MATRIX_NAMES:
        write_matrix(calib_dir / f"{name}.txt", getattr(calib, name))
