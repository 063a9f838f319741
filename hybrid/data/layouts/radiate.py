"""RADIATE (Heriot-Watt) polar radar scans: header-less PNGs and ``Navtech_Polar.txt``.

Folder: ``Navtech_Polar/<frame>.png`` and ``Navtech_Polar.txt`` (``Frame: 000001 Time:
1574859771.744660272``, one line per scan, seconds with ns digits). Each PNG is ``R`` rows by
400 columns, **without** the Navtech header: rows are range bins, columns the 400 azimuths of
one turn. RADIATE's Navtech CTS350-X is set to 100 m over the image's rows, so the bin size is
``100 m / R`` (0.1736 m for its 576 rows). With no encoder in the file, column ``j`` is azimuth
``j * 2 pi / 400`` (encoder count ``14 j``), clockwise from forward as every Navtech turns; with
no per-azimuth stamp, the azimuths are spread evenly over the recording's median scan period
around the file's stamp, taken as the scan stamp (azimuth ``floor(A/2) - 1``). Bin ``b`` is at
its centre ``(b + 0.5) res``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from hybrid.constants import RADAR_ENCODER_SIZE, RADAR_HZ
from hybrid.data.fileio import decode_png
from hybrid.data.layouts.base import RadarRecording, check_stamps_increasing, list_pngs, png_size
from hybrid.data.radar import RadarScan, scan_stamp_index
from hybrid.errors import DataError

NAME = "radiate"
AZIMUTHS = 400
MAX_RANGE_M = 100.0  # RADIATE's radar configuration: 100 m over the polar image's rows
FOLDER = "Navtech_Polar"
STAMPS = "Navtech_Polar.txt"


def probe(root: Path) -> str | None:
    """None when ``root`` is a RADIATE sequence with polar radar scans, else what is missing."""
    if not (root / STAMPS).is_file():
        return f"no {root / STAMPS}"
    paths = list_pngs(root / FOLDER)
    if not paths:
        return f"no PNGs in {root / FOLDER}"
    width, _ = png_size(paths[0])
    if width != AZIMUTHS:
        return f"{paths[0].name} is {width} columns wide, RADIATE has {AZIMUTHS} (one per azimuth)"
    return None


def read_stamps(path: Path) -> tuple[list[str], np.ndarray]:
    """``Navtech_Polar.txt`` -> (frame names, (N,) int64 µs); seconds are parsed as text so no
    digit is lost to a float.

    Raises:
        DataError: a line not of the form ``Frame: <n> Time: <s>.<frac>`` (names the line).
    """
    frames, stamps = [], []
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        f = line.split()
        sec, _, frac = f[3].partition(".") if len(f) == 4 else ("", "", "")
        if len(f) != 4 or f[0] != "Frame:" or f[2] != "Time:" or not f[1].isdigit() \
                or not sec.isdigit() or (frac and not frac.isdigit()):
            raise DataError(f"{path}:{n}: expected 'Frame: <n> Time: <seconds>', got {line.strip()!r}")
        frames.append(f[1])
        stamps.append(int(sec) * 1_000_000 + int((frac + "000000")[:6]))
    if not stamps:
        raise DataError(f"{path}: no frames")
    return frames, np.asarray(stamps, np.int64)


def open_recording(root: Path) -> RadarRecording:
    """The RADIATE scans listed in ``Navtech_Polar.txt``.

    Raises:
        DataError: not a RADIATE folder, a listed frame without its PNG, PNGs of different
            heights, a malformed line. SyncError: stamps not increasing.
    """
    reason = probe(root)
    if reason is not None:
        raise DataError(f"{root}: not a RADIATE radar folder: {reason}")
    txt = root / STAMPS
    frames, stamps = read_stamps(txt)
    paths = tuple(root / FOLDER / f"{name}.png" for name in frames)
    for n, p in enumerate(paths):
        if not p.is_file():
            raise DataError(f"{txt}:{n + 1}: frame {frames[n]} has no {p}")
    check_stamps_increasing(stamps, [p.name for p in paths], txt)
    _, bins = png_size(paths[0])
    res_m = MAX_RANGE_M / bins
    period_us = float(np.median(np.diff(stamps))) if len(stamps) > 1 else 1e6 / RADAR_HZ
    steps = np.arange(AZIMUTHS) - scan_stamp_index(AZIMUTHS)
    offsets_us = np.round(steps * period_us / AZIMUTHS).astype(np.int64)
    encoder = (np.arange(AZIMUTHS) * (RADAR_ENCODER_SIZE // AZIMUTHS)).astype(np.uint16)
    stamp_of = dict(zip(paths, stamps))

    def load(path: Path) -> RadarScan:
        img = decode_png(path, "radar", "scan")
        if img.ndim != 2 or img.dtype != np.uint8 or img.shape != (bins, AZIMUTHS):
            raise DataError(f"{path}: expected an 8-bit grayscale polar PNG of {bins} rows (range "
                            f"bins) x {AZIMUTHS} columns (azimuths), got {img.shape} {img.dtype}")
        return RadarScan(int(stamp_of[path]), stamp_of[path] + offsets_us, encoder,
                         np.ones(AZIMUTHS, bool), np.ascontiguousarray(img.T), res_m, 0.5 * res_m)

    return RadarRecording(NAME, root, paths, stamps, AZIMUTHS, bins, res_m, 0.5 * res_m, load,
                          "RADIATE (CTS350-X), header-less", None,
                          (f"{bins} rows over 100 m: {res_m:.4f} m", "range of bin b = (b + 0.5) * res",
                           f"azimuth stamps spread over the median period {period_us / 1e3:.1f} ms"))
