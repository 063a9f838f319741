"""What every real-radar layout reader shares: the recording record and the Navtech header rows.

A layout reader (one file per dataset, as kiss-icp has one dataloader per dataset) is a module
with ``NAME``, ``probe(root) -> str | None`` (None when ``root`` is that layout, else one phrase
naming what is missing) and ``open_recording(root) -> RadarRecording``. Scans come out as the
project's :class:`~hybrid.data.radar.RadarScan`, so ``polar_to_cartesian`` and both classical
front ends take them unchanged.

Boreas, Oxford and MulRan store a scan the same way (Navtech's own export): one PNG row per
azimuth, 8 bytes stamp, 2 bytes encoder count (of 5600 per turn), 1 flag byte, then the range
bins. They differ in the stamp unit (µs, MulRan ns), in what the flag byte means (valid, or
Boreas-RT's up/down chirp) and in the bin size, which the file does not store: each reader takes
it from the bin count and the dataset's documentation, never from a default.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from hybrid.constants import MAX_STAMP_US, RADAR_META_COLS, RADAR_VALID_FLAG
from hybrid.data.fileio import decode_png
from hybrid.data.radar import RadarScan, check_azimuth_stamps, check_encoder_counts, scan_stamp_index
from hybrid.errors import DataError, SyncError

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
NS_PER_US = 1000


@dataclass(frozen=True, eq=False)
class RadarRecording:
    """The scans of one real-radar folder, read lazily.

    Attributes:
        layout: layout name (``boreas``, ``oxford``, ``mulran``, ``radiate``).
        root: the folder.
        paths: one polar PNG per scan, in time order.
        stamps_us: (N,) int64 the dataset's own stamp of each scan [µs], strictly increasing
            (Oxford: the file name, first azimuth; RADIATE: ``Navtech_Polar.txt``; Boreas and
            MulRan: the file name when it is a stamp, else the header's scan stamp).
        num_azimuths, num_bins: polar size of every scan.
        range_res_m: bin size [m]; range_offset_m: range of bin 0 [m].
        variant: what the reader found inside the layout (e.g. ``Boreas-RT, up/down chirp``).
        ground_truth: the dataset's ground-truth file, None where it has none.
        notes: facts worth printing (the rule that gave the bin size).
    """

    layout: str
    root: Path
    paths: tuple[Path, ...]
    stamps_us: np.ndarray
    num_azimuths: int
    num_bins: int
    range_res_m: float
    range_offset_m: float
    loader: Callable[[Path], RadarScan] = field(repr=False)
    variant: str = ""
    ground_truth: Path | None = None
    notes: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.paths)

    def load(self, i: int) -> RadarScan:
        """Scan ``i`` as a :class:`RadarScan` (DataError / SyncError name the file)."""
        return self.loader(self.paths[i])

    @property
    def duration_s(self) -> float:
        return float(self.stamps_us[-1] - self.stamps_us[0]) * 1e-6 if len(self) > 1 else 0.0

    @property
    def rate_hz(self) -> float | None:
        return (len(self) - 1) / self.duration_s if self.duration_s > 0 else None


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) of a PNG from its IHDR chunk, without decoding it.

    Raises:
        DataError: unreadable or not a PNG.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(24)
    except OSError as err:
        raise DataError(f"{path}: radar PNG not readable: {err}") from err
    if len(head) < 24 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise DataError(f"{path}: not a PNG file ({len(head)} bytes read, no PNG signature/IHDR)")
    width, height = struct.unpack(">II", head[16:24])
    return int(width), int(height)


def list_pngs(folder: Path) -> list[Path]:
    """The ``*.png`` files of ``folder`` sorted by name (stamps and frame numbers sort right)."""
    return sorted(p for p in folder.glob("*.png") if p.is_file()) if folder.is_dir() else []


def stamp_of_name(path: Path) -> int | None:
    """A 16-digit µs or 19-digit ns file name as µs, None when the name is no stamp."""
    stem = path.stem
    if stem.isdigit() and len(stem) == 16:
        return int(stem)
    if stem.isdigit() and len(stem) == 19:
        return int(stem) // NS_PER_US
    return None


def header_stamp_unit(raw_stamps: np.ndarray) -> str | None:
    """``us`` or ``ns`` from the magnitude of a header's int64 stamps (a µs stamp of this century
    is below 4.1e15, a ns stamp above 1e17), None when neither fits."""
    first = int(raw_stamps[0])
    if 0 < first <= MAX_STAMP_US:
        return "us"
    if 0 < first // NS_PER_US <= MAX_STAMP_US and first >= 10 ** 17:
        return "ns"
    return None


def read_header_stamps(path: Path) -> np.ndarray:
    """The raw int64 header stamps (A,) of a Navtech-row PNG (decodes the image)."""
    img = decode_png(path, "radar", "scan")
    if img.ndim != 2 or img.shape[1] <= RADAR_META_COLS:
        raise DataError(f"{path}: expected a grayscale Navtech radar PNG with more than "
                        f"{RADAR_META_COLS} columns, got shape {img.shape}")
    return np.ascontiguousarray(img[:, :8]).view("<i8").reshape(-1)


@dataclass(frozen=True)
class HeaderRows:
    """Decoded Navtech header rows: azimuth stamps [µs], encoder counts, flag byte, power."""

    azimuth_t_us: np.ndarray
    encoder: np.ndarray
    flag: np.ndarray
    power: np.ndarray


def decode_header_rows(path: Path, expected_bins: int, stamp_unit: str) -> HeaderRows:
    """One Navtech-row PNG: checks shape, stamp unit, encoder range and stamp order.

    ``stamp_unit`` ``us`` or ``ns``: ns stamps are checked strictly increasing before they are
    floored to µs (the project's unit), and must stay so after it.

    Raises:
        DataError: not 8-bit grayscale, wrong column count, stamps of the other unit, encoder
            count >= 5600.
        SyncError: azimuth stamps not strictly increasing.
    """
    img = decode_png(path, "radar", "scan")
    cols = RADAR_META_COLS + expected_bins
    if img.ndim != 2 or img.dtype != np.uint8 or img.shape[1] != cols:
        raise DataError(f"{path}: expected an 8-bit grayscale radar PNG of {cols} columns "
                        f"({RADAR_META_COLS} header + {expected_bins} bins), got shape {img.shape} "
                        f"{img.dtype}")
    meta = np.ascontiguousarray(img[:, :RADAR_META_COLS])
    raw = meta[:, :8].copy().view("<i8").reshape(-1).astype(np.int64)
    unit = header_stamp_unit(raw)
    if unit != stamp_unit:
        raise DataError(f"{path}: header stamp {int(raw[0])} is not in {stamp_unit} "
                        f"(looks like {unit or 'neither µs nor ns'})")
    encoder = meta[:, 8:10].copy().view("<u2").reshape(-1).astype(np.uint16)
    check_encoder_counts(path, encoder)
    t_us = raw // NS_PER_US if unit == "ns" else raw
    for stamps, what in ((raw, unit), (t_us, "us")):
        check_azimuth_stamps(path, stamps, what)
    return HeaderRows(t_us, encoder, meta[:, 10].copy(), np.ascontiguousarray(img[:, RADAR_META_COLS:]))


def valid_from_flag(path: Path, flag: np.ndarray) -> np.ndarray:
    """The flag byte as the valid mask (255 valid, 0 not); any other value is an error."""
    bad = (flag != RADAR_VALID_FLAG) & (flag != 0)
    if np.any(bad):
        row = int(np.argmax(bad))
        raise DataError(f"{path}: azimuth row {row} has flag byte {int(flag[row])}, expected "
                        f"{RADAR_VALID_FLAG} (valid) or 0")
    return flag == RADAR_VALID_FLAG


def make_scan(rows: HeaderRows, valid: np.ndarray, range_res_m: float,
              range_offset_m: float) -> RadarScan:
    """The project's scan record (scan stamp = azimuth ``floor(A/2) - 1``, as Boreas)."""
    t = rows.azimuth_t_us
    return RadarScan(int(t[scan_stamp_index(len(t))]), t, rows.encoder, valid, rows.power,
                     float(range_res_m), float(range_offset_m))


def common_width(root: Path, paths: list[Path]) -> int:
    """The PNG width shared by all ``paths``; a file of another width is named.

    Raises:
        DataError: widths differ.
    """
    width = png_size(paths[0])[0]
    for p in paths[1:]:
        w = png_size(p)[0]
        if w != width:
            raise DataError(f"{p}: radar PNG is {w} columns wide, {paths[0].name} is {width}; "
                            f"one recording has one bin count")
    return width



def header_width_mismatch(root: Path, paths: list[Path], layout: str, bins: int) -> str | None:
    """None when every PNG is the header plus ``bins`` columns wide, else what was found."""
    width = common_width(root, paths)
    if width != RADAR_META_COLS + bins:
        return (f"{paths[0].name} is {width} columns wide, {layout} has {RADAR_META_COLS + bins} "
                f"({RADAR_META_COLS} header + {bins} bins)")
    return None

def check_stamps_increasing(stamps_us: np.ndarray, names: list[str], where: Path) -> None:
    """SyncError naming the first scan whose stamp does not follow the previous one."""
    steps = np.diff(stamps_us)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0)) + 1
        raise SyncError(f"{where}: scan {names[i]} stamp {int(stamps_us[i])} µs is not after "
                        f"{names[i - 1]} ({int(stamps_us[i - 1])} µs)")


def header_scan_stamps(paths: list[Path], stamp_unit: str) -> np.ndarray:
    """Per file: the name's stamp when it is one, else the header's scan stamp (azimuth
    ``floor(A/2) - 1``) in µs."""
    out = np.empty(len(paths), np.int64)
    for n, p in enumerate(paths):
        named = stamp_of_name(p)
        if named is None:
            raw = read_header_stamps(p)
            named = int(raw[scan_stamp_index(len(raw))])
            named = named // NS_PER_US if stamp_unit == "ns" else named
        out[n] = named
    return out


def average_bins(scan: RadarScan, factor: int) -> RadarScan:
    """``scan`` with each run of ``factor`` range bins averaged into one bin ``factor`` times as
    long (the trailing partial run dropped).

    Real scans have bins of 4-6 cm; a cartesian image of 0.25-0.5 m pixels samples one bin in
    5-10 by bilinear lookup, which keeps the speckle of that bin instead of the mean power of
    the pixel's footprint. Averaging first makes the image the footprint's mean. Bin ``B`` covers
    bins ``factor B .. factor B + factor - 1``, so its centre is ``(factor - 1) / 2`` old bins
    beyond their first: that shifts the range offset.
    """
    if factor < 1:
        raise DataError(f"average_bins: factor must be >= 1, got {factor}")
    if factor == 1:
        return scan
    num_az, num_bins = scan.power.shape
    keep = (num_bins // factor) * factor
    power = scan.power[:, :keep].reshape(num_az, keep // factor, factor).mean(axis=2)
    return RadarScan(scan.t_us, scan.azimuth_t_us, scan.encoder, scan.valid,
                     np.round(power).astype(np.uint8), scan.range_res_m * factor,
                     scan.range_offset_m + 0.5 * (factor - 1) * scan.range_res_m)
