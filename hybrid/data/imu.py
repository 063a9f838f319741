"""Boreas IMU files ``applanix/imu_raw.csv`` and ``applanix/imu.csv``, and per-frame IMU slices.

File format (DESIGN §4)::

    GPSTime,angvel_z,angvel_y,angvel_x,accelz,accely,accelx

i.e. columns ``t, wz, wy, wx, az, ay, ax`` (note the reversed axis order) with angular rate
[rad/s] and acceleration [m/s^2]. :class:`ImuData` stores ``[x, y, z]``.

Frames and gravity are explicit (never guessed):

* ``imu_raw.csv``: raw IMU body frame (``ImuFrame.IMU``), specific force including gravity.
* ``imu.csv``: Applanix/body frame (``ImuFrame.APPLANIX``: x right, y forward, z up), extracted
  from the post-processed solution; real Boreas reports it with gravity removed.

**Handedness note.** DESIGN §4 calls the raw IMU frame "x back, y left, z up", which is
left-handed. ``hybrid/data/calib.py`` defines the default ``T_applanix_imu`` as the right-handed
x back, y left, z down; :func:`to_body` only needs ``calib.T_applanix_imu`` to be a proper
rotation (which ``read_calibration`` guarantees), so both vectors rotate the same way:
``omega_b = R_applanix_imu @ omega_imu`` and ``acc_b = R_applanix_imu @ acc_imu``. The lever arm
between the IMU and the Applanix origin is ignored (its centripetal/Euler terms are a few
mm/s^2 at car rates and the Boreas value is unpublished).
"""
from __future__ import annotations

import enum
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybrid.constants import MAX_IMU_ACC_MPS2, MAX_IMU_GYRO_RPS
from hybrid.data.calib import Calibration
from hybrid.data.fileio import (
    US_DIGITS,
    check_stamp_range,
    check_value_range,
    format_csv,
    read_numeric_csv,
    write_text_atomic,
)
from hybrid.errors import DataError, SyncError

IMU_CSV_HEADER = ("GPSTime", "angvel_z", "angvel_y", "angvel_x", "accelz", "accely", "accelx")


class ImuFrame(str, enum.Enum):
    """Frame of the IMU samples."""

    IMU = "imu"  # raw IMU body frame
    APPLANIX = "applanix"  # Applanix = vehicle body frame b


def _readonly(a: np.ndarray, dtype: type) -> np.ndarray:
    out = np.array(a, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class ImuData:
    """IMU samples.

    Attributes:
        t_us: (N,) int64 stamps [µs], strictly increasing.
        omega: (N, 3) angular rate [rad/s] in ``frame``, ``[x, y, z]``.
        acc: (N, 3) acceleration [m/s^2] in ``frame``, ``[x, y, z]``; specific force when
            ``gravity_included`` (a level IMU at rest reads +g up), else gravity removed.
        frame: frame of both vectors.
        gravity_included: whether ``acc`` contains gravity.
    """

    t_us: np.ndarray
    omega: np.ndarray
    acc: np.ndarray
    frame: ImuFrame = ImuFrame.IMU
    gravity_included: bool = True

    def __post_init__(self) -> None:
        t_us = np.asarray(self.t_us)
        if t_us.ndim != 1 or not np.issubdtype(t_us.dtype, np.integer):
            raise DataError(f"ImuData.t_us: expected (N,) integer stamps, got {t_us.shape} {t_us.dtype}")
        n = len(t_us)
        for name in ("omega", "acc"):
            shape = np.shape(getattr(self, name))
            if shape != (n, 3):
                raise DataError(f"ImuData.{name}: expected shape ({n}, 3), got {shape}")
        steps = np.diff(t_us)
        if np.any(steps <= 0):
            i = int(np.argmax(steps <= 0)) + 1
            raise SyncError(f"ImuData: stamp {int(t_us[i])} µs at index {i} is not after "
                            f"{int(t_us[i - 1])} µs (expected strictly increasing)")
        object.__setattr__(self, "t_us", _readonly(t_us, np.int64))
        object.__setattr__(self, "omega", _readonly(self.omega, np.float64))
        object.__setattr__(self, "acc", _readonly(self.acc, np.float64))
        object.__setattr__(self, "frame", ImuFrame(self.frame))
        object.__setattr__(self, "gravity_included", bool(self.gravity_included))

    def __len__(self) -> int:
        return int(self.t_us.shape[0])

    def _replace(self, t_us: np.ndarray, omega: np.ndarray, acc: np.ndarray,
                 frame: ImuFrame | None = None) -> "ImuData":
        return ImuData(t_us, omega, acc, self.frame if frame is None else frame,
                       self.gravity_included)


def read_imu_csv(path: str | Path, frame: ImuFrame | str = ImuFrame.IMU,
                 gravity_included: bool = True) -> ImuData:
    """Read a Boreas IMU CSV; ``frame`` and ``gravity_included`` describe the file's content.

    Raises:
        DataError: missing/empty file, wrong header, wrong column count, non-numeric field,
            NaN/inf (names file and 1-based line).
        SyncError: non-monotonic or duplicate stamps (file and line).
    """
    t_us, v = read_numeric_csv(path, IMU_CSV_HEADER, "IMU")
    check_stamp_range(path, t_us, "IMU")
    check_value_range(path, v, {h: i for i, h in enumerate(IMU_CSV_HEADER[1:4])}, MAX_IMU_GYRO_RPS,
                      "rad/s", "IMU")
    check_value_range(path, v, {h: i + 3 for i, h in enumerate(IMU_CSV_HEADER[4:])}, MAX_IMU_ACC_MPS2,
                      "m/s^2", "IMU")
    # File order is z, y, x for both vectors; store [x, y, z].
    return ImuData(t_us, v[:, [2, 1, 0]], v[:, [5, 4, 3]], ImuFrame(frame), gravity_included)


def write_imu_csv(path: str | Path, imu: ImuData, stamp_digits: int = US_DIGITS) -> None:
    """Write ``imu`` in the Boreas IMU CSV format (atomic; floats exact via ``repr``).

    The file does not record frame or gravity: the file name (imu_raw.csv / imu.csv) does.
    """
    values = np.concatenate([imu.omega[:, ::-1], imu.acc[:, ::-1]], axis=1)
    write_text_atomic(path, format_csv(IMU_CSV_HEADER, imu.t_us, values, stamp_digits))


def to_body(imu: ImuData, calib: Calibration) -> ImuData:
    """Rotate raw-IMU-frame samples into the Applanix/body frame with ``calib.T_applanix_imu``.

    Samples already in the Applanix frame are returned unchanged.
    """
    if imu.frame is ImuFrame.APPLANIX:
        return imu
    R_b_imu = np.asarray(calib.T_applanix_imu)[:3, :3]
    return imu._replace(imu.t_us, imu.omega @ R_b_imu.T, imu.acc @ R_b_imu.T, ImuFrame.APPLANIX)


def from_body(imu: ImuData, calib: Calibration) -> ImuData:
    """Inverse of :func:`to_body`: Applanix-frame samples -> raw IMU frame (for the simulator)."""
    if imu.frame is ImuFrame.IMU:
        return imu
    R_b_imu = np.asarray(calib.T_applanix_imu)[:3, :3]
    return imu._replace(imu.t_us, imu.omega @ R_b_imu, imu.acc @ R_b_imu, ImuFrame.IMU)


def _check_covers(imu: ImuData, t0_us: int, t1_us: int, what: str) -> None:
    if t1_us <= t0_us:
        raise SyncError(f"{what}: interval [{t0_us}, {t1_us}] µs is empty or reversed")
    if len(imu) < 2 or t0_us < imu.t_us[0] or t1_us > imu.t_us[-1]:
        span = f"[{int(imu.t_us[0])}, {int(imu.t_us[-1])}]" if len(imu) else "empty"
        raise SyncError(f"{what}: IMU samples {span} µs do not cover [{t0_us}, {t1_us}] µs")


def _interp(imu: ImuData, t_ref_us: int, offsets_us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of ``(omega, acc)`` at ``t_ref_us + offsets_us`` (float offsets
    [µs] keep sub-µs precision; the queries must lie inside the IMU span)."""
    offsets_us = np.asarray(offsets_us, dtype=np.float64)
    # Work on the samples bracketing the queries only: O(log N) per frame, not O(N).
    lo = max(int(np.searchsorted(imu.t_us, t_ref_us + int(np.floor(offsets_us.min())),
                                 side="right")) - 1, 0)
    hi = min(int(np.searchsorted(imu.t_us, t_ref_us + int(np.ceil(offsets_us.max())),
                                 side="left")) + 1, len(imu))
    t_src = (imu.t_us[lo:hi] - t_ref_us).astype(np.float64)  # small offsets: exact in float64
    omega = np.stack([np.interp(offsets_us, t_src, imu.omega[lo:hi, k]) for k in range(3)], axis=1)
    acc = np.stack([np.interp(offsets_us, t_src, imu.acc[lo:hi, k]) for k in range(3)], axis=1)
    return omega, acc


def resample_imu(imu: ImuData, t0_us: int, t1_us: int, n: int = 48) -> np.ndarray:
    """``n`` samples uniformly spaced over ``[t0_us, t1_us]`` (both ends included), linear
    interpolation, in the frame of ``imu``.

    Returns:
        (n, 6) float64 ``[acc(3), omega(3)]`` (the network's IMU layout).

    Raises:
        SyncError: the IMU does not cover the interval, or the interval is empty.
    """
    if n < 2:
        raise DataError(f"resample_imu: need n >= 2 samples, got {n}")
    _check_covers(imu, int(t0_us), int(t1_us), "resample_imu")
    omega, acc = _interp(imu, int(t0_us), np.linspace(0.0, float(int(t1_us) - int(t0_us)), n))
    return np.concatenate([acc, omega], axis=1)


def slice_imu(imu: ImuData, t0_us: int, t1_us: int) -> ImuData:
    """Raw samples strictly inside ``(t0_us, t1_us)`` plus samples interpolated exactly at
    ``t0_us`` and ``t1_us`` (for preintegration over exactly one frame).

    Raises:
        SyncError: the IMU does not cover the interval, or the interval is empty.
    """
    t0_us, t1_us = int(t0_us), int(t1_us)
    _check_covers(imu, t0_us, t1_us, "slice_imu")
    inside = slice(int(np.searchsorted(imu.t_us, t0_us, side="right")),
                   int(np.searchsorted(imu.t_us, t1_us, side="left")))  # t0 < t < t1
    ends_omega, ends_acc = _interp(imu, t0_us, np.array([0.0, float(t1_us - t0_us)]))
    t_us = np.concatenate([[t0_us], imu.t_us[inside], [t1_us]]).astype(np.int64)
    omega = np.concatenate([ends_omega[:1], imu.omega[inside], ends_omega[1:]])
    acc = np.concatenate([ends_acc[:1], imu.acc[inside], ends_acc[1:]])
    return imu._replace(t_us, omega, acc)
