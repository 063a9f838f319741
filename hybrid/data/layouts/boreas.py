"""Boreas radar scans: the original 3360-bin Navtech scans and Boreas-RT's 6848-bin ones.

Folder: a Boreas sequence (``radar/<t_us>.png``) or a folder of Boreas radar PNGs. Row layout
(DESIGN §4): µs stamp, encoder count, flag byte, power. The bin size is not in the PNG:

* 6848 bins: Boreas-RT (2024), 0.04381 m (the spinning-radar-doppler test frame's sensor);
* 3360 bins: 0.0596 m before 2021-09-21, 0.04381 m from that day (Boreas's radar upgrade; the
  date of the scan's own header stamp decides, so no folder name is needed);
* any bin count, when the folder has the simulator's ``metadata.yaml`` with ``radar.range_res_m``.

The flag byte is a valid flag (255/0) in the original scans; in Boreas-RT it alternates 0/255
row by row, marking the up and down chirps of the Doppler-enabled radar (each chirp's ranges are
shifted by the Doppler effect in opposite directions). A scan whose flags alternate is read with
every azimuth valid; :func:`chirp_flags` gives the flag per azimuth.
"""
from __future__ import annotations

import datetime as _dt
from pathlib import Path

import numpy as np

from hybrid.configio import load_yaml_text
from hybrid.constants import (
    RADAR_META_COLS,
    RADAR_RANGE_OFFSET_M,
    RADAR_RANGE_RES_M,
    RADAR_RANGE_RES_NEW_M,
    RADAR_RES_CHANGE_DATE,
)
from hybrid.data.layouts.base import (
    RadarRecording,
    check_stamps_increasing,
    common_width,
    decode_header_rows,
    header_scan_stamps,
    header_stamp_unit,
    list_pngs,
    make_scan,
    read_header_stamps,
    valid_from_flag,
)
from hybrid.data.fileio import decode_png
from hybrid.data.radar import RadarScan
from hybrid.errors import ConfigError, DataError

NAME = "boreas"
BINS_ORIGINAL = 3360
BINS_RT = 6848
_METADATA = "metadata.yaml"
_CHANGE_US = int(_dt.datetime.fromisoformat(RADAR_RES_CHANGE_DATE)
                 .replace(tzinfo=_dt.timezone.utc).timestamp() * 1_000_000)


def _scan_folder(root: Path) -> Path:
    return root / "radar" if (root / "radar").is_dir() else root


def _metadata_res_m(root: Path) -> float | None:
    path = root / _METADATA
    if not path.is_file():
        return None
    try:
        data = load_yaml_text(path.read_text(), str(path)) or {}
    except (ConfigError, OSError, UnicodeDecodeError) as err:
        raise DataError(f"{path}: not readable: {err}") from err
    radar = data.get("radar") if isinstance(data, dict) else None
    value = radar.get("range_res_m") if isinstance(radar, dict) else None
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise DataError(f"{path}: radar.range_res_m must be a number > 0 m, got {value!r}")
    return float(value)


def _bin_size(root: Path, num_bins: int, first_stamp_us: int) -> tuple[float, str] | str:
    """(bin size [m], the rule that gave it), or the reason no rule applies."""
    from_meta = _metadata_res_m(root)
    if from_meta is not None:
        return from_meta, f"bin size from {_METADATA}"
    if num_bins == BINS_RT:
        return RADAR_RANGE_RES_NEW_M, "6848 bins: Boreas-RT, 0.04381 m"
    if num_bins == BINS_ORIGINAL:
        if first_stamp_us >= _CHANGE_US:
            return RADAR_RANGE_RES_NEW_M, f"3360 bins from {RADAR_RES_CHANGE_DATE}: 0.04381 m"
        return RADAR_RANGE_RES_M, f"3360 bins before {RADAR_RES_CHANGE_DATE}: 0.0596 m"
    return (f"{num_bins} bins is no Boreas bin count ({BINS_ORIGINAL}, {BINS_RT}) and there is no "
            f"{_METADATA} radar.range_res_m")


def probe(root: Path) -> str | None:
    """None when ``root`` holds Boreas radar PNGs, else what is missing."""
    folder = _scan_folder(root)
    paths = list_pngs(folder)
    if not paths:
        return f"no radar PNGs in {root / 'radar'} or {root}"
    bins = common_width(root, paths) - RADAR_META_COLS
    if bins < 1:
        return f"{paths[0].name} has no range bins after the {RADAR_META_COLS} header columns"
    raw = read_header_stamps(paths[0])
    unit = header_stamp_unit(raw)
    if unit != "us":
        return f"{paths[0].name}: header stamps are {unit or 'neither µs nor ns'}, Boreas has µs"
    res = _bin_size(root, bins, int(raw[0]))
    return res if isinstance(res, str) else None


def chirp_flags(path: Path) -> np.ndarray | None:
    """(A,) uint8 flag byte of a Boreas-RT scan (alternating 0/255: the chirp direction of each
    azimuth), None for a scan whose flag byte is the valid flag."""
    raw_flags = _read_flags(path)
    return raw_flags if _alternates(raw_flags) else None


def _read_flags(path: Path) -> np.ndarray:
    return decode_png(path, "radar", "scan")[:, 10].copy()


def _alternates(flag: np.ndarray) -> bool:
    return len(flag) > 1 and bool(np.all(np.isin(flag, (0, 255)))) and bool(np.all(flag[1:] != flag[:-1]))


def open_recording(root: Path) -> RadarRecording:
    """The Boreas scans of ``root`` (checked with :func:`probe` first).

    Raises:
        DataError: not a Boreas folder (the reason), unreadable files.
    """
    reason = probe(root)
    if reason is not None:
        raise DataError(f"{root}: not a Boreas radar folder: {reason}")
    paths = list_pngs(_scan_folder(root))
    bins = common_width(root, paths) - RADAR_META_COLS
    raw = read_header_stamps(paths[0])
    res_m, rule = _bin_size(root, bins, int(raw[0]))
    is_rt = _alternates(_read_flags(paths[0]))
    variant = "Boreas-RT, flag byte = up/down chirp" if is_rt else "original, flag byte = valid"

    def load(path: Path) -> RadarScan:
        rows = decode_header_rows(path, bins, "us")
        # an alternating flag byte is the chirp direction (Boreas-RT), not a validity mask
        valid = np.ones(len(rows.flag), bool) if _alternates(rows.flag) else valid_from_flag(path, rows.flag)
        return make_scan(rows, valid, res_m, RADAR_RANGE_OFFSET_M)

    stamps = header_scan_stamps(paths, "us")
    check_stamps_increasing(stamps, [p.name for p in paths], root)
    return RadarRecording(NAME, root, tuple(paths), stamps, len(raw), bins, res_m,
                          RADAR_RANGE_OFFSET_M, load, variant, None,
                          (rule, "range of bin b = b * res - 0.31 m (pyboreas)"))
