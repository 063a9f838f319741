"""Boreas ground-truth pose CSVs (``applanix/{lidar,radar,camera}_poses.csv``).

File format (DESIGN §4), one header line then one row per pose::

    GPSTime,easting,northing,altitude,vel_east,vel_north,vel_up,roll,pitch,heading,angvel_z,angvel_y,angvel_x

* ``GPSTime``: integer stamp; 16 digits (or fewer) = microseconds, 19 digits = nanoseconds. The
  digit count decides, per row; nanoseconds are truncated to microseconds (as Boreas' own file
  names are). 17/18-digit stamps are ambiguous and rejected.
* ``easting, northing, altitude`` [m] and ``vel_*`` [m/s] in the fixed ENU frame.
* ``roll, pitch, heading`` [rad]: orientation of the sensor frame, converted by
  :func:`hybrid.geometry.boreas_rotation` (the only place the Boreas angle convention lives).
* ``angvel_z, angvel_y, angvel_x`` [rad/s]: angular velocity in the *sensor* frame; note the
  reversed column order. :class:`PoseTable` stores it as ``[x, y, z]``.

The reader checks everything a broken or hand-edited file can get wrong and raises
:class:`~hybrid.errors.DataError` (format) or :class:`~hybrid.errors.SyncError` (stamps) naming the
file and the 1-based line. :func:`write_text_atomic` is the atomic writer shared by the writers of
``hybrid/data`` and ``hybrid/trajectory.py``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybrid.constants import MAX_ABS_POSITION_M, MAX_IMU_GYRO_RPS, MAX_SPEED_MPS
from hybrid.data.fileio import as_path, check_stamp_range, check_value_range
from hybrid.data.fileio import write_text_atomic  # noqa: F401  (re-exported)
from hybrid.errors import DataError, SyncError
from hybrid.geometry import boreas_angles, boreas_rotation, interpolate_poses, make_pose

POSE_CSV_HEADER = (
    "GPSTime,easting,northing,altitude,vel_east,vel_north,vel_up,"
    "roll,pitch,heading,angvel_z,angvel_y,angvel_x"
)
_N_COLS = 13
_US_DIGITS = 16
_NS_DIGITS = 19
_NS_PER_US = 1000


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class PoseTable:
    """Ground-truth poses of one sensor, in ENU.

    Attributes:
        t_us: (N,) int64 stamps [µs], strictly increasing.
        T_enu_sensor: (N, 4, 4) float64 poses; maps sensor coordinates into ENU.
        vel_enu: (N, 3) float64 velocity [m/s] in ENU.
        omega_sensor: (N, 3) float64 angular velocity [rad/s] in the sensor frame, ``[x, y, z]``.

    Arrays are copied and made read-only on construction. Shape errors are programming errors
    (``ValueError``); non-increasing stamps are a :class:`SyncError`.
    """

    t_us: np.ndarray
    T_enu_sensor: np.ndarray
    vel_enu: np.ndarray
    omega_sensor: np.ndarray

    def __post_init__(self) -> None:
        t_us = np.asarray(self.t_us)
        if t_us.ndim != 1 or not np.issubdtype(t_us.dtype, np.integer):
            raise ValueError(f"PoseTable.t_us: expected (N,) integer array, got {t_us.shape} {t_us.dtype}")
        n = t_us.shape[0]
        expected = {"T_enu_sensor": (n, 4, 4), "vel_enu": (n, 3), "omega_sensor": (n, 3)}
        for name, shape in expected.items():
            shape_found = np.shape(getattr(self, name))
            if shape_found != shape:
                raise ValueError(f"PoseTable.{name}: expected shape {shape}, got {shape_found}")
        bad = np.nonzero(np.diff(t_us) <= 0)[0]
        if bad.size:
            i = int(bad[0])
            raise SyncError(
                f"PoseTable: stamps must be strictly increasing; index {i + 1} has "
                f"{int(t_us[i + 1])} us after {int(t_us[i])} us"
            )
        object.__setattr__(self, "t_us", _readonly(t_us.astype(np.int64)))
        for name in expected:
            object.__setattr__(self, name, _readonly(np.asarray(getattr(self, name), dtype=np.float64)))

    def __len__(self) -> int:
        return int(self.t_us.shape[0])

    @property
    def positions_enu(self) -> np.ndarray:
        """(N, 3) sensor origin in ENU [m]."""
        return self.T_enu_sensor[:, :3, 3]

    def slice_time(self, t0_us: int, t1_us: int) -> PoseTable:
        """Poses with ``t0_us <= t_us <= t1_us`` (both ends inclusive), as a new table.

        Raises:
            SyncError: if the interval is empty/reversed or holds no pose.
        """
        if t1_us < t0_us:
            raise SyncError(f"PoseTable.slice_time: reversed interval [{t0_us}, {t1_us}] us")
        keep = (self.t_us >= t0_us) & (self.t_us <= t1_us)
        if not np.any(keep):
            raise SyncError(
                f"PoseTable.slice_time: no pose in [{t0_us}, {t1_us}] us; table spans "
                f"[{int(self.t_us[0])}, {int(self.t_us[-1])}] us"
            )
        return PoseTable(self.t_us[keep], self.T_enu_sensor[keep], self.vel_enu[keep],
                         self.omega_sensor[keep])

    def interpolate(self, t_us: np.ndarray) -> np.ndarray:
        """Poses ``T_enu_sensor`` (M, 4, 4) at stamps ``t_us`` (M,) [µs].

        Linear in translation, geodesic in rotation (:func:`hybrid.geometry.interpolate_poses`).
        No extrapolation: every query must lie within the table's time span.

        Raises:
            SyncError: if a query is outside ``[t_us[0], t_us[-1]]``.
        """
        q = np.atleast_1d(np.asarray(t_us, dtype=np.int64))
        lo, hi = int(self.t_us[0]), int(self.t_us[-1])
        outside = (q < lo) | (q > hi)
        if np.any(outside):
            bad = int(q[np.argmax(outside)])
            raise SyncError(
                f"PoseTable.interpolate: query {bad} us outside the pose span [{lo}, {hi}] us "
                f"({int(outside.sum())} of {q.size} queries outside)"
            )
        if len(self) == 1:
            return np.repeat(self.T_enu_sensor[None, 0], q.size, axis=0)
        return interpolate_poses(self.t_us, self.T_enu_sensor, q)


def _parse_stamp_us(field: str, where: str) -> int:
    """A GPSTime field -> µs; 19 digits are ns (truncated to µs), up to 16 digits are µs."""
    text = field.strip()
    if not text.isdigit():
        raise DataError(f"{where}: GPSTime must be a non-negative integer stamp, found {text!r}")
    n_digits = len(text.lstrip("0")) or 1
    if n_digits <= _US_DIGITS:
        return int(text)
    if n_digits == _NS_DIGITS:
        return int(text) // _NS_PER_US
    raise DataError(
        f"{where}: GPSTime {text!r} has {n_digits} digits; expected <= {_US_DIGITS} (us) "
        f"or {_NS_DIGITS} (ns)"
    )


def read_pose_csv(path: str | Path) -> PoseTable:
    """Read a Boreas pose CSV into a :class:`PoseTable` (stamps in µs, poses ``T_enu_sensor``).

    Raises:
        DataError: missing/empty file, wrong header, wrong column count, non-numeric or
            non-finite value (message names the file and 1-based line).
        SyncError: duplicate or decreasing stamps (names the line and both stamps).
    """
    path = as_path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise DataError(f"{path}: pose CSV not found") from err
    except (OSError, UnicodeDecodeError) as err:
        raise DataError(f"{path}: cannot read pose CSV: {err}") from err
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise DataError(f"{path}: empty pose CSV; expected header {POSE_CSV_HEADER!r}")
    header = lines[0].strip().lstrip("\ufeff")
    if header != POSE_CSV_HEADER:
        raise DataError(f"{path}:1: wrong header; expected {POSE_CSV_HEADER!r}, found {header!r}")

    stamps: list[int] = []
    values: list[list[float]] = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue  # tolerate blank lines (e.g. a trailing newline pair)
        where = f"{path}:{lineno}"
        fields = line.split(",")
        if len(fields) != _N_COLS:
            raise DataError(f"{where}: expected {_N_COLS} comma-separated columns, found {len(fields)}")
        t_us = _parse_stamp_us(fields[0], where)
        row = []
        for name, field in zip(POSE_CSV_HEADER.split(",")[1:], fields[1:]):
            try:
                v = float(field)
            except ValueError as err:
                raise DataError(f"{where}: column {name!r} is not a number: {field.strip()!r}") from err
            if not math.isfinite(v):
                raise DataError(f"{where}: column {name!r} is not finite: {field.strip()!r}")
            row.append(v)
        if stamps and t_us <= stamps[-1]:
            kind = "duplicate" if t_us == stamps[-1] else "decreasing"
            raise SyncError(f"{where}: {kind} stamp {t_us} us after {stamps[-1]} us")
        stamps.append(t_us)
        values.append(row)
    if not stamps:
        raise DataError(f"{path}: pose CSV has a header but no pose rows")

    v = np.asarray(values, dtype=np.float64)
    check_stamp_range(path, stamps, "pose")
    names = POSE_CSV_HEADER.split(",")[1:]
    check_value_range(path, v, {n: i for i, n in enumerate(names[0:3])}, MAX_ABS_POSITION_M, "m", "pose")
    check_value_range(path, v, {n: i + 3 for i, n in enumerate(names[3:6])}, MAX_SPEED_MPS, "m/s", "pose")
    check_value_range(path, v, {n: i + 6 for i, n in enumerate(names[6:9])}, 4 * math.pi, "rad", "pose")
    check_value_range(path, v, {n: i + 9 for i, n in enumerate(names[9:12])}, MAX_IMU_GYRO_RPS, "rad/s",
                      "pose")
    R_enu_sensor = boreas_rotation(v[:, 6], v[:, 7], v[:, 8])
    T_enu_sensor = make_pose(R_enu_sensor, v[:, 0:3])
    # File order is angvel_z, angvel_y, angvel_x; the table stores [x, y, z].
    omega_sensor = v[:, [11, 10, 9]]
    return PoseTable(np.asarray(stamps, dtype=np.int64), T_enu_sensor, v[:, 3:6], omega_sensor)


def _fmt(x: float) -> str:
    return repr(float(x))  # shortest repr that round-trips exactly


def write_pose_csv(path: str | Path, table: PoseTable, stamp_digits: int = 16) -> None:
    """Write ``table`` as a Boreas pose CSV, atomically.

    Args:
        path: output file; its folder must exist.
        table: the poses; orientation written as Boreas ``roll, pitch, heading``.
        stamp_digits: 16 writes µs stamps; 19 writes ns (``t_us * 1000``), which needs 16-digit
            µs stamps so that the reader's digit-count rule reads them back.

    Raises:
        DataError: unsupported ``stamp_digits`` or stamps that cannot be written with it.
    """
    if stamp_digits not in (_US_DIGITS, _NS_DIGITS):
        raise DataError(f"{path}: stamp_digits must be {_US_DIGITS} or {_NS_DIGITS}, got {stamp_digits}")
    t_us = table.t_us
    if np.any(t_us < 0) or np.any(t_us >= 10**_US_DIGITS):
        raise DataError(f"{path}: stamps must be in [0, 1e16) us to be written, "
                        f"got [{t_us.min()}, {t_us.max()}]")
    if stamp_digits == _NS_DIGITS and np.any(t_us < 10 ** (_US_DIGITS - 1)):
        raise DataError(f"{path}: 19-digit ns stamps need 16-digit us stamps, found {int(t_us.min())} us")
    scale = 1 if stamp_digits == _US_DIGITS else _NS_PER_US
    rpy = boreas_angles(table.T_enu_sensor[:, :3, :3])
    pos = table.T_enu_sensor[:, :3, 3]
    out = [POSE_CSV_HEADER]
    for i in range(len(table)):
        w = table.omega_sensor[i]
        fields = [str(int(t_us[i]) * scale)]
        fields += [_fmt(x) for x in pos[i]] + [_fmt(x) for x in table.vel_enu[i]]
        fields += [_fmt(x) for x in rpy[i]] + [_fmt(w[2]), _fmt(w[1]), _fmt(w[0])]
        out.append(",".join(fields))
    write_text_atomic(path, "\n".join(out) + "\n")
