"""Trajectory record and its text formats: Boreas odometry, TUM and KITTI.

A :class:`Trajectory` is a sequence of stamped poses ``T_world_sensor`` (maps sensor coordinates
into the world frame), the project's convention everywhere. The file formats differ:

* **Boreas odometry** (pyboreas benchmark, one ``<sequence>.txt`` per sequence): each line is an
  int64 µs stamp then the 12 entries of the upper 3x4 of a pose, row-major, space-separated.
  pyboreas stores the *inverse* pose ``T_sensor_world`` (its ground truth is
  ``T_applanix_lidar @ inv(T_enu_lidar)``), which is why the translations of a real prediction
  file are ~4.5e6 m: ``-R^T t`` of a UTM position. The conversion happens in exactly one place,
  :func:`_boreas_file_to_world` / its inverse (the same function: inversion is an involution).
* **TUM** (``t x y z qx qy qz qw``): stamp in seconds, ``T_world_sensor`` as position and a
  Hamilton unit quaternion (scalar last). Seconds are converted to µs by rounding.
* **KITTI** (12 values per line, no stamps): ``T_world_sensor`` upper 3x4, row-major. Stamps are
  not stored; the reader takes them from the caller (default ``0, 1, 2, ...``).

Every file the project writes says its frame (the sensor whose ``T_world_sensor`` it holds):
TUM files in a first comment line ``# frame: radar`` (evo skips ``#`` lines); Boreas odometry
files, which pyboreas reads without skipping comments, in the file name, ``<name>_<frame>.txt``
(pyboreas maps ``<sequence>_<anything>.txt`` to its sequence). :func:`read_frame` reads either.

Readers accept a path or a text stream (``io.StringIO``); writers accept a path (written
atomically) or a stream. Malformed lines raise :class:`~hybrid.errors.DataError` naming the
source, the 1-based line, and expected versus found value counts; stamps must be strictly
increasing (:class:`~hybrid.errors.SyncError`). Parsed rotations are re-orthonormalised (SVD) to
undo text rounding, as pyboreas' ``enforce_orthog`` does (the parsing: ``trajectory_text.py``).
"""
from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybrid.errors import DataError, SyncError
from hybrid.geometry import inverse, make_pose, quat_to_rot, relative, rot_to_quat
from hybrid.trajectory_text import (N_POSE, Source, check_nonempty, floats, fmt_float, poses_from_12, read_lines,
                                    rows, source_name, stamp_us, write_text)

_US_PER_S = 1_000_000

# Sensor frames a trajectory file can be in (the frame of ``T_world_sensor``).
FRAMES = ("radar", "applanix", "lidar", "camera")
_FRAME_KEY = "frame:"


@dataclass(frozen=True)
class Trajectory:
    """Stamped poses of one sensor in a world frame.

    Attributes:
        t_us: (N,) int64 stamps [µs], strictly increasing.
        T_world_sensor: (N, 4, 4) float64 poses (sensor -> world).

    Arrays are copied and read-only. Shape errors are ``ValueError``; non-increasing stamps a
    :class:`SyncError`.
    """

    t_us: np.ndarray
    T_world_sensor: np.ndarray

    def __post_init__(self) -> None:
        t_us = np.asarray(self.t_us)
        if t_us.ndim != 1 or not np.issubdtype(t_us.dtype, np.integer):
            raise ValueError(f"Trajectory.t_us: expected (N,) integer array, got {t_us.shape} {t_us.dtype}")
        T = np.asarray(self.T_world_sensor, dtype=np.float64)
        if T.shape != (t_us.shape[0], 4, 4):
            raise ValueError(
                f"Trajectory.T_world_sensor: expected shape ({t_us.shape[0]}, 4, 4), got {T.shape}")
        bad = np.nonzero(np.diff(t_us) <= 0)[0]
        if bad.size:
            i = int(bad[0])
            raise SyncError(
                f"Trajectory: stamps must be strictly increasing; index {i + 1} has "
                f"{int(t_us[i + 1])} us after {int(t_us[i])} us"
            )
        t_us = t_us.astype(np.int64, copy=True)
        T = T.copy()
        t_us.setflags(write=False)
        T.setflags(write=False)
        object.__setattr__(self, "t_us", t_us)
        object.__setattr__(self, "T_world_sensor", T)

    def __len__(self) -> int:
        return int(self.t_us.shape[0])

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) sensor origin in the world frame [m]."""
        return self.T_world_sensor[:, :3, 3]

    def path_length_m(self) -> float:
        """Total length of the polyline through :attr:`positions` [m]."""
        return float(np.sum(np.linalg.norm(np.diff(self.positions, axis=0), axis=1)))

    def relative_poses(self) -> np.ndarray:
        """(N-1, 4, 4) consecutive relative poses ``T_k_k1 = inv(T_w_k) @ T_w_k1``."""
        return relative(self.T_world_sensor[:-1], self.T_world_sensor[1:])

    def transformed(self, T_new_world: np.ndarray) -> Trajectory:
        """The same trajectory expressed in another world frame: ``T_new_world @ T_world_sensor``."""
        return Trajectory(self.t_us, np.asarray(T_new_world, dtype=np.float64) @ self.T_world_sensor)

    def __getitem__(self, index: slice | np.ndarray) -> Trajectory:
        """Sub-trajectory by slice or boolean/integer index array (stamps stay increasing)."""
        return Trajectory(self.t_us[index], self.T_world_sensor[index])


def _boreas_file_to_world(T: np.ndarray) -> np.ndarray:
    """pyboreas odometry files hold ``T_sensor_world``; inside the project we use ``T_world_sensor``.

    THE conversion point of the Boreas odometry format, used both ways (inverse is an involution).
    """
    return inverse(T)


# --------------------------------------------------------------------------------------------
# Boreas odometry format
# --------------------------------------------------------------------------------------------

def read_boreas_odometry(src: Source) -> Trajectory:
    """Read a pyboreas odometry file (``t_us`` + 12 values of ``T_sensor_world``) -> T_world_sensor.

    Raises:
        DataError: missing file, wrong value count, non-numeric value (names the line), no poses.
        SyncError: non-increasing stamps.
    """
    stamps, values = [], []
    for where, fields in rows(src, 1 + N_POSE, "Boreas odometry"):
        stamps.append(stamp_us(fields[0], where))
        values.append(floats(fields[1:], where))
        if len(stamps) > 1 and stamps[-1] <= stamps[-2]:
            raise SyncError(f"{where}: stamp {stamps[-1]} us not after {stamps[-2]} us")
    check_nonempty(len(stamps), src)
    return Trajectory(np.asarray(stamps, dtype=np.int64), _boreas_file_to_world(poses_from_12(values)))


def write_boreas_odometry(dst: Source, traj: Trajectory) -> None:
    """Write ``traj`` in the pyboreas odometry format (stores ``T_sensor_world``; exact reprs)."""
    T_file = _boreas_file_to_world(traj.T_world_sensor)
    lines = [" ".join([str(int(t))] + [fmt_float(x) for x in T[:3].ravel()]) for t, T in zip(traj.t_us, T_file)]
    write_text(dst, "".join(line + "\n" for line in lines))


# --------------------------------------------------------------------------------------------
# TUM format
# --------------------------------------------------------------------------------------------

def read_tum(src: Source) -> Trajectory:
    """Read a TUM trajectory (``t[s] x y z qx qy qz qw``, ``T_world_sensor``).

    Raises:
        DataError: wrong value count, non-numeric value, zero quaternion, no poses.
        SyncError: non-increasing stamps (after rounding to µs).
    """
    stamps, poses = [], []
    for where, fields in rows(src, 8, "TUM"):
        v = floats(fields, where)
        q = np.asarray(v[4:8])
        if np.linalg.norm(q) < 1e-12:
            raise DataError(f"{where}: zero quaternion; expected a unit quaternion qx qy qz qw")
        stamps.append(int(round(v[0] * _US_PER_S)))  # seconds -> µs at the file boundary
        poses.append(make_pose(quat_to_rot(q), v[1:4]))
        if len(stamps) > 1 and stamps[-1] <= stamps[-2]:
            raise SyncError(f"{where}: stamp {stamps[-1]} us not after {stamps[-2]} us")
    check_nonempty(len(stamps), src)
    return Trajectory(np.asarray(stamps, dtype=np.int64), np.stack(poses))


def write_tum(dst: Source, traj: Trajectory, frame: str | None = None) -> None:
    """Write ``traj`` as TUM (stamps in seconds with 6 decimals, i.e. exact µs).

    ``frame`` (one of :data:`FRAMES`) goes into the header line ``# frame: <frame>``.
    """
    lines = [] if frame is None else [f"# {_FRAME_KEY} {_check_frame(frame, source_name(dst))}"]
    for t, T in zip(traj.t_us, traj.T_world_sensor):
        t = int(t)
        stamp = f"{t // _US_PER_S}.{t % _US_PER_S:06d}"
        values = list(T[:3, 3]) + list(rot_to_quat(T[:3, :3]))
        lines.append(" ".join([stamp] + [fmt_float(x) for x in values]))
    write_text(dst, "".join(line + "\n" for line in lines))


# --------------------------------------------------------------------------------------------
# KITTI format
# --------------------------------------------------------------------------------------------

def read_kitti(src: Source, t_us: np.ndarray | None = None) -> Trajectory:
    """Read a KITTI pose file (12 values of ``T_world_sensor`` per line, no stamps).

    Args:
        src: path or text stream.
        t_us: (N,) stamps to attach [µs]; ``None`` gives ``0, 1, ..., N-1``.

    Raises:
        DataError: wrong value count, non-numeric value, no poses, or ``len(t_us) != N``.
    """
    values = [floats(fields, where) for where, fields in rows(src, N_POSE, "KITTI")]
    check_nonempty(len(values), src)
    poses = poses_from_12(values)
    stamps = np.arange(len(poses), dtype=np.int64) if t_us is None else np.asarray(t_us, dtype=np.int64)
    if stamps.shape != (len(poses),):
        raise DataError(f"{source_name(src)}: {len(poses)} KITTI poses but {stamps.shape[0]} stamps given")
    return Trajectory(stamps, poses)


def write_kitti(dst: Source, traj: Trajectory) -> None:
    """Write ``traj`` as KITTI (stamps dropped; exact reprs)."""
    lines = [" ".join(fmt_float(x) for x in T[:3].ravel()) for T in traj.T_world_sensor]
    write_text(dst, "".join(line + "\n" for line in lines))


# --------------------------------------------------------------------------------------------
# Frame of a file
# --------------------------------------------------------------------------------------------

def _check_frame(frame: str, where: str) -> str:
    if frame not in FRAMES:
        raise DataError(f"{where}: unknown frame {frame!r}; expected one of {', '.join(FRAMES)}")
    return frame


def boreas_file_name(name: str, frame: str) -> str:
    """``<name>_<frame>.txt``: the Boreas odometry file name that carries its frame."""
    return f"{name}_{_check_frame(frame, name)}.txt"


def _frame_from_header(lines: list[str], where: str) -> str | None:
    for line in lines:
        text = line.strip()
        if not text:
            continue
        if not text.startswith("#"):
            return None  # the header ends at the first pose line
        body = text[1:].strip()
        if body.lower().startswith(_FRAME_KEY):
            return _check_frame(body[len(_FRAME_KEY):].strip(), where)
    return None


def _frame_from_name(path: Path) -> str | None:
    tail = path.stem.rsplit("_", 1)
    return tail[1] if len(tail) == 2 and tail[1] in FRAMES else None


def read_frame(src: Source) -> str | None:
    """The frame a trajectory file declares: its ``# frame:`` header line, else (for a path) the
    ``_<frame>`` suffix of its name; ``None`` if it declares none.

    Raises:
        DataError: unknown frame name in the header; header and name disagree; unreadable file.
    """
    name = source_name(src)
    if not isinstance(src, (str, Path)):
        pos = src.tell() if src.seekable() else None
        text = src.read()
        if pos is not None:
            src.seek(pos)
        return _frame_from_header(text.splitlines(), name)
    header = _frame_from_header(read_lines(src), name)
    from_name = _frame_from_name(Path(src))
    if header and from_name and header != from_name:
        raise DataError(f"{name}: header says frame {header!r} but the file name says {from_name!r}")
    return header or from_name


def as_text(writer, traj: Trajectory, **kwargs) -> str:  # type: ignore[no-untyped-def]
    """Convenience: the text a writer (``write_tum`` ...) would produce for ``traj``."""
    buf = io.StringIO()
    writer(buf, traj, **kwargs)
    return buf.getvalue()


def write_trajectory_files(directory: str | Path, name: str, traj: Trajectory, frame: str
                           ) -> list[Path]:
    """``<directory>/<name>_<frame>.txt`` (Boreas odometry) and ``<name>_<frame>.tum`` (TUM with
    the ``# frame:`` header), each written atomically. Returns the two paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    txt = directory / boreas_file_name(name, frame)
    tum = txt.with_suffix(".tum")
    write_boreas_odometry(txt, traj)
    write_tum(tum, traj, frame=frame)
    return [txt, tum]


def read_trajectory(path: str | Path) -> Trajectory:
    """Read a ``.tum`` file as TUM and anything else as Boreas odometry."""
    return read_tum(path) if Path(path).suffix.lower() == ".tum" else read_boreas_odometry(path)
