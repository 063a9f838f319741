"""GNSS position fixes ``applanix/gnss.csv`` (not part of real Boreas; written by the simulator).

Format (ARCHITECTURE.md)::

    GPSTime,easting,northing,altitude,std_east,std_north,std_up

One fix per row: antenna position in the fixed ENU frame [m] and its 1-sigma per axis [m].
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybrid.constants import MAX_ABS_POSITION_M, MAX_GNSS_SIGMA_M
from hybrid.data.fileio import (US_DIGITS, check_stamp_range, check_value_range, format_csv,
                                read_numeric_csv, write_text_atomic)
from hybrid.errors import DataError, SyncError

GNSS_CSV_HEADER = ("GPSTime", "easting", "northing", "altitude", "std_east", "std_north", "std_up")


@dataclass(frozen=True, eq=False)
class GnssFixes:
    """GNSS fixes of the antenna.

    Attributes:
        t_us: (N,) int64 stamps [µs], strictly increasing (N may be 0: a full outage).
        pos_enu: (N, 3) antenna position in ENU [m].
        sigma_enu_m: (N, 3) 1-sigma of each ENU axis [m], > 0.
    """

    t_us: np.ndarray
    pos_enu: np.ndarray
    sigma_enu_m: np.ndarray

    def __post_init__(self) -> None:
        t_us = np.asarray(self.t_us)
        if t_us.ndim != 1 or not np.issubdtype(t_us.dtype, np.integer):
            raise DataError(f"GnssFixes.t_us: expected (N,) integer stamps, got {t_us.shape} {t_us.dtype}")
        n = len(t_us)
        for name in ("pos_enu", "sigma_enu_m"):
            shape = np.shape(getattr(self, name))
            if shape != (n, 3):
                raise DataError(f"GnssFixes.{name}: expected shape ({n}, 3), got {shape}")
        if np.any(np.diff(t_us) <= 0):
            i = int(np.argmax(np.diff(t_us) <= 0)) + 1
            raise SyncError(f"GnssFixes: stamp {int(t_us[i])} µs at index {i} is not after "
                            f"{int(t_us[i - 1])} µs")
        for name in ("t_us", "pos_enu", "sigma_enu_m"):
            arr = np.array(getattr(self, name), dtype=np.int64 if name == "t_us" else np.float64)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return int(self.t_us.shape[0])


def read_gnss_csv(path: str | Path) -> GnssFixes:
    """Read ``gnss.csv``; a header-only file is a valid empty set of fixes.

    Raises:
        DataError: missing file, wrong header, wrong column count, non-numeric, NaN/inf, or a
            sigma <= 0 (names file and 1-based line).
        SyncError: non-monotonic or duplicate stamps.
    """
    path = Path(path)
    t_us, v = read_numeric_csv(path, GNSS_CSV_HEADER, "GNSS", allow_empty=True)
    check_stamp_range(path, t_us, "GNSS")
    check_value_range(path, v, {h: i for i, h in enumerate(GNSS_CSV_HEADER[1:4])}, MAX_ABS_POSITION_M,
                      "m", "GNSS")
    check_value_range(path, v, {h: i + 3 for i, h in enumerate(GNSS_CSV_HEADER[4:])}, MAX_GNSS_SIGMA_M,
                      "m", "GNSS")
    bad = np.any(v[:, 3:] <= 0, axis=1)
    if np.any(bad):
        # Line of the first bad row: count the non-blank data lines (the reader skips blanks).
        data_lines = [i for i, line in enumerate(path.read_text().splitlines()[1:], start=2)
                      if line.strip()]
        r = int(np.argmax(bad))
        raise DataError(f"{path}:{data_lines[r]}: GNSS sigma must be > 0 m, found "
                        f"std_east/north/up = {v[r, 3:].tolist()}")
    return GnssFixes(t_us, v[:, :3], v[:, 3:])


def write_gnss_csv(path: str | Path, fixes: GnssFixes, stamp_digits: int = US_DIGITS) -> None:
    """Write ``fixes`` as ``gnss.csv`` (atomic; floats exact via ``repr``)."""
    values = np.concatenate([fixes.pos_enu, fixes.sigma_enu_m], axis=1)
    write_text_atomic(path, format_csv(GNSS_CSV_HEADER, fixes.t_us, values, stamp_digits))
