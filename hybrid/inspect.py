"""``hybrid inspect``: counts, rates, gaps and weather of one Boreas sequence.

:func:`inspect_sequence` returns a plain JSON-serialisable dict (the CLI prints it with
``--json``); :func:`format_inspect` renders it as a text table. Reading is light: stamps come from
file names and CSVs, no image is decoded.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hybrid.constants import US_PER_S
from hybrid.data.config import DataConfig
from hybrid.data.frames import find_gaps
from hybrid.data.sequence import BoreasSequence



def _stream(t_us: np.ndarray, max_gap_s: float | None) -> dict[str, Any]:
    """Count, span, mean rate [Hz] and gaps (> ``max_gap_s``) of a stamp stream."""
    n = int(len(t_us))
    out: dict[str, Any] = {"count": n, "t_first_us": int(t_us[0]) if n else None,
                           "t_last_us": int(t_us[-1]) if n else None, "duration_s": 0.0,
                           "rate_hz": None, "gaps": []}
    if n >= 2:
        duration = (int(t_us[-1]) - int(t_us[0])) / US_PER_S
        out["duration_s"] = duration
        out["rate_hz"] = (n - 1) / duration if duration > 0 else None
    if max_gap_s is not None:
        out["gaps"] = [{"t_us": t, "length_s": length} for t, length in find_gaps(t_us, max_gap_s)]
    return out


def inspect_sequence(path: str | Path, cfg: DataConfig | None = None) -> dict[str, Any]:
    """Summarise a sequence: per sensor count/rate/span/gaps, duration, path length, weather.

    Path length [m] is the sum of the steps between consecutive ``radar_poses.csv`` positions
    (None without radar poses). Gaps are steps longer than ``cfg.max_gap_<sensor>_s``.

    Raises:
        DataError: not a readable Boreas sequence (names the missing/malformed file).
    """
    cfg = cfg if cfg is not None else DataConfig()
    seq = BoreasSequence(path, cfg)
    sensors: dict[str, Any] = {
        "radar": _stream(seq.radar_stamps_us, cfg.max_gap_radar_s),
        "camera": _stream(seq.camera_stamps_us, cfg.max_gap_camera_s),
        f"imu ({cfg.imu_file.value}.csv)": _stream(seq.imu_stamps_us, cfg.max_gap_imu_s),
    }
    gnss = seq.gnss()
    if gnss is not None:
        sensors["gnss"] = _stream(gnss.t_us, None)
    path_length_m = None
    if seq.has_poses("radar"):
        poses = seq.poses("radar")
        sensors["radar poses"] = _stream(poses.t_us, None)
        steps = np.diff(poses.positions_enu, axis=0)
        path_length_m = float(np.linalg.norm(steps, axis=1).sum())
    radar = sensors["radar"]
    return {
        "sequence": seq.name,
        "path": str(seq.root),
        "weather": seq.weather,
        "duration_s": radar["duration_s"],
        "path_length_m": path_length_m,
        "radar_range_res_m": seq.range_res_m,
        "sensors": sensors,
        "num_gaps": sum(len(s["gaps"]) for s in sensors.values()),
    }


def format_inspect(report: dict[str, Any]) -> str:
    """Text table of an :func:`inspect_sequence` report."""
    length = report["path_length_m"]
    lines = [
        f"sequence   {report['sequence']}",
        f"weather    {report['weather']}",
        f"duration   {report['duration_s']:.1f} s",
        f"path       {'n/a' if length is None else f'{length:.1f} m'}",
        f"radar res  {report['radar_range_res_m']:.5f} m/bin",
        "",
        f"{'sensor':<22}{'count':>8}{'rate [Hz]':>11}{'span [s]':>10}{'gaps':>6}  longest gap",
    ]
    for name, s in report["sensors"].items():
        rate = "-" if s["rate_hz"] is None else f"{s['rate_hz']:.2f}"
        longest = max((g["length_s"] for g in s["gaps"]), default=None)
        longest_txt = "" if longest is None else f"{longest:.3f} s"
        lines.append(f"{name:<22}{s['count']:>8}{rate:>11}{s['duration_s']:>10.1f}"
                     f"{len(s['gaps']):>6}  {longest_txt}")
    return "\n".join(lines)


def is_boreas_sequence(path: str | Path) -> bool:
    """A full Boreas sequence folder (``applanix/``, ``calib/``, ``radar/``): what
    :func:`inspect_sequence` reads; other folders go to the real-radar layouts."""
    from hybrid.data.sequence import REQUIRED_DIRS

    return all((Path(path) / sub).is_dir() for sub in REQUIRED_DIRS)


def inspect_radar_folder(path: str | Path, layout: str | None = None) -> dict[str, Any]:
    """Summarise a real-radar folder of any layout of :mod:`hybrid.data.layouts`: the layout
    (detected unless given), scans, bins, bin size, rate, duration, ground truth.

    Raises:
        DataError: one line: no layout matches (what each misses), several do, or a file is bad.
    """
    from hybrid.data.layouts import open_recording

    rec = open_recording(path, layout)
    stream = _stream(rec.stamps_us, None)
    return {
        "path": str(rec.root),
        "layout": rec.layout,
        "variant": rec.variant,
        "scans": len(rec),
        "azimuths": rec.num_azimuths,
        "range_bins": rec.num_bins,
        "range_res_m": rec.range_res_m,
        "range_offset_m": rec.range_offset_m,
        "max_range_m": rec.range_offset_m + rec.num_bins * rec.range_res_m,
        "rate_hz": stream["rate_hz"],
        "duration_s": stream["duration_s"],
        "t_first_us": stream["t_first_us"],
        "t_last_us": stream["t_last_us"],
        "ground_truth": None if rec.ground_truth is None else str(rec.ground_truth),
        "notes": list(rec.notes),
    }


def format_radar_folder(report: dict[str, Any]) -> str:
    """Text table of an :func:`inspect_radar_folder` report."""
    rate = "-" if report["rate_hz"] is None else f"{report['rate_hz']:.2f} Hz"
    return "\n".join([
        f"layout     {report['layout']} ({report['variant']})",
        f"scans      {report['scans']} x {report['azimuths']} azimuths",
        f"bins       {report['range_bins']} of {report['range_res_m']:.5f} m "
        f"(to {report['max_range_m']:.1f} m)",
        f"rate       {rate}",
        f"duration   {report['duration_s']:.2f} s",
        f"truth      {report['ground_truth'] or 'none'}",
    ] + [f"note       {n}" for n in report["notes"]])
