"""Oxford Radar RobotCar: ``radar/<t_us>.png``, ``radar.timestamps`` and ``gt/radar_odometry.csv``.

The PNG rows are Navtech's (µs stamp, encoder count of 5600, valid byte, power) with 3768 range
bins of 0.0438 m (the dataset's documented 4.38 cm: 165 m). The file name and the
``radar.timestamps`` line are the scan's first azimuth stamp. The Oxford SDK puts bin ``b`` at
the centre ``(b + 0.5) res`` (its polar-to-cartesian samples ``(r - res/2) / res``), so bin 0 is
at +res/2 here, not at Boreas's -0.31 m.

Ground truth (``gt/radar_odometry.csv``; columns ``source_timestamp, destination_timestamp, x, y,
z, roll, pitch, yaw, source_radar_timestamp, destination_radar_timestamp``): one row per pair of
consecutive scans, the *source* being the later scan. Checked against the registrations of the
real scans (``benchmarks/real_radar_accuracy.py``): ``(x, y, yaw)`` is the planar pose of the
later (source) scan in the earlier (destination) scan's radar frame, ``T_dest_source``: a
forward drive has ``x > 0``, and the registrations agree with it within 0.2 m, while its
inverse is off by the whole motion.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybrid.data.layouts.base import (
    RadarRecording,
    check_stamps_increasing,
    header_width_mismatch,
    decode_header_rows,
    list_pngs,
    make_scan,
    valid_from_flag,
)
from hybrid.data.radar import RadarScan
from hybrid.errors import DataError

NAME = "oxford"
BINS = 3768
RANGE_RES_M = 0.0438  # Oxford Radar RobotCar documentation: 4.38 cm bins, 3768 of them
TIMESTAMPS = "radar.timestamps"
GROUND_TRUTH = Path("gt") / "radar_odometry.csv"
_GT_COLUMNS = ("source_timestamp", "destination_timestamp", "x", "y", "z", "roll", "pitch", "yaw",
               "source_radar_timestamp", "destination_radar_timestamp")


def probe(root: Path) -> str | None:
    """None when ``root`` is an Oxford radar folder, else what is missing."""
    if not (root / TIMESTAMPS).is_file():
        return f"no {root / TIMESTAMPS}"
    paths = list_pngs(root / "radar")
    if not paths:
        return f"no PNGs in {root / 'radar'}"
    mismatch = header_width_mismatch(root, paths, "Oxford", BINS)
    if mismatch:
        return mismatch
    return None


def read_timestamps(path: Path) -> np.ndarray:
    """``radar.timestamps``: one ``<t_us> <chunk>`` per line -> (N,) int64 µs.

    Raises:
        DataError: a line that is not a 16-digit stamp and an integer (names file and line).
    """
    stamps = []
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.split()
        if len(fields) != 2 or not fields[0].isdigit() or len(fields[0]) != 16 \
                or not fields[1].lstrip("-").isdigit():
            raise DataError(f"{path}:{n}: expected '<16-digit µs stamp> <chunk>', got {line.strip()!r}")
        stamps.append(int(fields[0]))
    if not stamps:
        raise DataError(f"{path}: no stamps")
    return np.asarray(stamps, np.int64)


def open_recording(root: Path) -> RadarRecording:
    """The scans listed in ``radar.timestamps``, each ``radar/<t_us>.png``.

    Raises:
        DataError: not an Oxford folder, a listed scan without its PNG, a malformed line.
        SyncError: stamps not increasing.
    """
    reason = probe(root)
    if reason is not None:
        raise DataError(f"{root}: not an Oxford radar folder: {reason}")
    ts_path = root / TIMESTAMPS
    stamps = read_timestamps(ts_path)
    paths = tuple(root / "radar" / f"{t}.png" for t in stamps)
    for n, p in enumerate(paths):
        if not p.is_file():
            raise DataError(f"{ts_path}: stamp {stamps[n]} (entry {n + 1}) has no {p}")
    check_stamps_increasing(stamps, [p.name for p in paths], ts_path)
    offset_m = 0.5 * RANGE_RES_M

    def load(path: Path) -> RadarScan:
        rows = decode_header_rows(path, BINS, "us")
        return make_scan(rows, valid_from_flag(path, rows.flag), RANGE_RES_M, offset_m)

    gt = root / GROUND_TRUTH
    return RadarRecording(NAME, root, paths, stamps, decode_header_rows(paths[0], BINS, "us").power.shape[0],
                          BINS, RANGE_RES_M, offset_m, load, "Oxford Radar RobotCar (CTS350-X)",
                          gt if gt.is_file() else None,
                          ("3768 bins: Oxford, 0.0438 m", "range of bin b = (b + 0.5) * res (Oxford SDK)"))


@dataclass(frozen=True)
class RadarOdometry:
    """Rows of ``gt/radar_odometry.csv``: source (later) and destination (earlier) radar scan
    stamps [µs] and the planar pose ``(x [m], y [m], yaw [rad])`` of the source scan in the
    destination scan's radar frame (module docstring)."""

    source_us: np.ndarray
    destination_us: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    yaw_rad: np.ndarray


def read_radar_odometry(path: Path) -> RadarOdometry:
    """Read the dataset's radar odometry ground truth.

    Raises:
        DataError: missing file, wrong header, a row that is not 10 numbers (names the line).
    """
    if not path.is_file():
        raise DataError(f"{path}: ground-truth file not found")
    lines = path.read_text().splitlines()
    if not lines or tuple(c.strip() for c in lines[0].split(",")) != _GT_COLUMNS:
        raise DataError(f"{path}:1: expected the header {','.join(_GT_COLUMNS)}")
    rows = []
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.split(",")
        try:
            if len(fields) != len(_GT_COLUMNS):
                raise ValueError
            rows.append((int(fields[8]), int(fields[9]), float(fields[2]), float(fields[3]),
                         float(fields[7])))
        except ValueError:
            raise DataError(f"{path}:{n}: expected {len(_GT_COLUMNS)} numbers, got {line.strip()!r}") from None
    src, dst, x, y, yaw = (np.asarray(c) for c in zip(*rows)) if rows else ([],) * 5
    return RadarOdometry(np.asarray(src, np.int64), np.asarray(dst, np.int64), np.asarray(x, float),
                         np.asarray(y, float), np.asarray(yaw, float))


def _se2(x: float, y: float, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def ground_truth_pose(gt: RadarOdometry, t_from_us: int, t_to_us: int) -> np.ndarray:
    """``T_from_to`` (3, 3) planar pose of scan ``t_to_us`` in scan ``t_from_us``'s radar frame
    (``t_from_us`` earlier), composed over the consecutive rows between them.

    Raises:
        DataError: a scan between the two stamps has no row.
    """
    index = {int(d): i for i, d in enumerate(gt.destination_us)}
    T = np.eye(3)
    t = int(t_from_us)
    while t != int(t_to_us):
        i = index.get(t)
        if i is None or int(gt.source_us[i]) > int(t_to_us):
            raise DataError(f"{GROUND_TRUTH}: no row from radar stamp {t} towards {t_to_us}")
        T = T @ _se2(gt.x_m[i], gt.y_m[i], gt.yaw_rad[i])
        t = int(gt.source_us[i])
    return T
