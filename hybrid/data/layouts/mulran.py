"""MulRan (KAIST) polar radar scans: Navtech rows with the stamp in nanoseconds.

Folder: PNGs of ``11 + 3360`` columns (``sensor_data/radar/polar/`` in the dataset, or the scans
themselves), named by their 19-digit ns stamp or by frame number. Each row: int64 **ns** stamp,
encoder count of 5600, valid byte, then 3360 bins of 0.0596 m (MulRan's Navtech CIR204-H, the
sensor of early Boreas). What tells MulRan from early Boreas is the stamp unit in the header: a
ns stamp of this century is above 1e17, a µs one below 4.1e15. Ns stamps are floored to µs, the
project's unit, after checking they increase. Bin ``b`` is at its centre ``(b + 0.5) res``, the
Navtech SDK convention the Oxford SDK also uses.
"""
from __future__ import annotations

from pathlib import Path

from hybrid.data.layouts.base import (
    RadarRecording,
    check_stamps_increasing,
    header_width_mismatch,
    decode_header_rows,
    header_scan_stamps,
    header_stamp_unit,
    list_pngs,
    make_scan,
    read_header_stamps,
    valid_from_flag,
)
from hybrid.data.radar import RadarScan
from hybrid.errors import DataError

NAME = "mulran"
BINS = 3360
RANGE_RES_M = 0.0596  # MulRan's CIR204-H: 3360 bins to 200 m


def _scan_folder(root: Path) -> Path:
    for sub in (Path("sensor_data") / "radar" / "polar", Path("polar")):
        if (root / sub).is_dir():
            return root / sub
    return root


def probe(root: Path) -> str | None:
    """None when ``root`` holds MulRan polar PNGs, else what is missing."""
    folder = _scan_folder(root)
    paths = list_pngs(folder)
    if not paths:
        return f"no polar PNGs in {folder}"
    mismatch = header_width_mismatch(root, paths, "MulRan", BINS)
    if mismatch:
        return mismatch
    unit = header_stamp_unit(read_header_stamps(paths[0]))
    if unit != "ns":
        return f"{paths[0].name}: header stamps are {unit or 'neither µs nor ns'}, MulRan has ns"
    return None


def open_recording(root: Path) -> RadarRecording:
    """The MulRan scans of ``root``, in name order.

    Raises:
        DataError: not a MulRan folder (the reason). SyncError: scan stamps not increasing.
    """
    reason = probe(root)
    if reason is not None:
        raise DataError(f"{root}: not a MulRan radar folder: {reason}")
    paths = list_pngs(_scan_folder(root))
    offset_m = 0.5 * RANGE_RES_M

    def load(path: Path) -> RadarScan:
        rows = decode_header_rows(path, BINS, "ns")
        return make_scan(rows, valid_from_flag(path, rows.flag), RANGE_RES_M, offset_m)

    stamps = header_scan_stamps(paths, "ns")
    check_stamps_increasing(stamps, [p.name for p in paths], root)
    return RadarRecording(NAME, root, tuple(paths), stamps, len(read_header_stamps(paths[0])), BINS,
                          RANGE_RES_M, offset_m, load, "MulRan (CIR204-H), ns header stamps", None,
                          ("3360 bins with ns stamps: MulRan, 0.0596 m",
                           "range of bin b = (b + 0.5) * res"))
