"""Fault injection for simulated sequences (see :class:`hybrid.sim.config.FaultConfig`).

Faults come from the config (``sim.faults``) or from CLI specs (:func:`parse_fault_specs`)::

    camera_blackout:START_S:END_S[:missing]   images black (default) or absent in [start, end)
    radar_drop:N                              N random radar scans have no file
    imu_gap:START_S:END_S                     no IMU rows in [start, end) (both IMU files)
    jitter:SIGMA_US                           reported radar/camera stamps off by N(0, sigma)
    corrupt:radar | corrupt:camera            one file in the middle truncated to half its size

The writer asks the small functions below what to do; each fault draws from its own seeded
stream, so enabling one fault never changes the sensor data of another.
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from hybrid.errors import SimulationError
from hybrid.sim.config import BlackoutMode, FaultConfig
from hybrid.sim.gnss import in_intervals

_SPEC_HELP = ("camera_blackout:START_S:END_S[:missing], radar_drop:N, imu_gap:START_S:END_S, "
              "jitter:SIGMA_US, corrupt:radar|camera")


def _floats(spec: str, parts: list[str], n: int) -> list[float]:
    if len(parts) != n:
        raise SimulationError(f"fault spec {spec!r}: expected {n} number(s) after the name, got "
                              f"{len(parts)}; valid specs: {_SPEC_HELP}")
    try:
        return [float(p) for p in parts]
    except ValueError as err:
        raise SimulationError(f"fault spec {spec!r}: {parts} are not numbers; valid specs: "
                              f"{_SPEC_HELP}") from err


def parse_fault_specs(specs: tuple[str, ...] | list[str], base: FaultConfig | None = None) -> FaultConfig:
    """Add CLI fault specs to ``base`` (default: no faults) and return the new FaultConfig.

    Raises:
        SimulationError: unknown fault name, wrong number of fields, non-numeric or invalid value.
    """
    cfg = base if base is not None else FaultConfig()
    blackouts = list(cfg.camera_blackouts)
    gaps = list(cfg.imu_gaps)
    mode, drop, jitter, corrupt = cfg.camera_blackout_mode, cfg.radar_drop, cfg.timestamp_jitter_us, list(cfg.corrupt)
    for spec in specs:
        name, *parts = spec.strip().split(":")
        if name == "camera_blackout":
            if len(parts) == 3:
                try:
                    mode = BlackoutMode(parts.pop())
                except ValueError as err:
                    raise SimulationError(f"fault spec {spec!r}: mode must be 'black' or "
                                          f"'missing'") from err
            lo, hi = _floats(spec, parts, 2)
            blackouts.append((lo, hi))
        elif name == "imu_gap":
            gaps.append(tuple(_floats(spec, parts, 2)))
        elif name == "radar_drop":
            (n,) = _floats(spec, parts, 1)
            if n != int(n):
                raise SimulationError(f"fault spec {spec!r}: N must be a whole number of scans")
            drop += int(n)
        elif name == "jitter":
            (jitter,) = _floats(spec, parts, 1)
        elif name == "corrupt":
            if len(parts) != 1:
                raise SimulationError(f"fault spec {spec!r}: expected corrupt:radar or corrupt:camera")
            corrupt.append(parts[0])
        else:
            raise SimulationError(f"fault spec {spec!r}: unknown fault {name!r}; valid specs: {_SPEC_HELP}")
    try:
        return dataclasses.replace(cfg, camera_blackouts=tuple(blackouts), imu_gaps=tuple(gaps),
                                   camera_blackout_mode=mode, radar_drop=drop,
                                   timestamp_jitter_us=float(jitter),
                                   corrupt=tuple(dict.fromkeys(corrupt)))
    except ValueError as err:
        raise SimulationError(f"fault specs {list(specs)}: {err}") from err


def dropped_radar_scans(n_scans: int, cfg: FaultConfig, rng: np.random.Generator) -> set[int]:
    """Indices of the radar scans whose file is not written (never the first or last two)."""
    if cfg.radar_drop == 0:
        return set()
    candidates = np.arange(2, max(n_scans - 2, 2))
    if cfg.radar_drop > len(candidates):
        raise SimulationError(f"fault radar_drop:{cfg.radar_drop}: the sequence has only "
                              f"{n_scans} radar scans ({len(candidates)} droppable)")
    return {int(i) for i in rng.choice(candidates, size=cfg.radar_drop, replace=False)}


def camera_blackout(t_rel_s: np.ndarray, cfg: FaultConfig) -> np.ndarray:
    """Mask (N,) of camera frames (times since the piece start [s]) inside a blackout."""
    return in_intervals(t_rel_s, cfg.camera_blackouts)


def imu_keep(t_rel_s: np.ndarray, cfg: FaultConfig) -> np.ndarray:
    """Mask (N,) of IMU rows kept (outside every IMU gap)."""
    return ~in_intervals(t_rel_s, cfg.imu_gaps)


def jitter_stamps(t_us: np.ndarray, period_us: float, cfg: FaultConfig,
                  rng: np.random.Generator) -> np.ndarray:
    """Reported stamps: ``t_us + round(N(0, sigma))``, clipped to +-(period/2 - 1) us so that
    stamps stay strictly increasing. Without jitter the stamps are returned unchanged."""
    t_us = np.asarray(t_us, dtype=np.int64)
    if cfg.timestamp_jitter_us == 0:
        return t_us.copy()
    lim = period_us / 2.0 - 1.0
    offset = np.clip(rng.normal(0.0, cfg.timestamp_jitter_us, t_us.shape), -lim, lim)
    return t_us + np.round(offset).astype(np.int64)


def corrupt_index(n_files: int) -> int:
    """The file that a ``corrupt`` fault truncates: the middle one."""
    return n_files // 2


def truncate_file(path: str | Path) -> None:
    """Corrupt ``path`` by keeping only the first half of its bytes (atomically replaced)."""
    path = Path(path)
    data = path.read_bytes()
    tmp = path.with_name(f".{path.name}.trunc.tmp")
    tmp.write_bytes(data[: len(data) // 2])
    os.replace(tmp, path)


def check_fault_times(cfg: FaultConfig, duration_s: float) -> None:
    """Every timed fault (camera blackout, IMU gap) must start inside the drive.

    Raises:
        SimulationError: a fault interval starts at or after ``duration_s`` (it would silently do
            nothing: the sequence would come out clean).
    """
    for kind, intervals in (("camera_blackout", cfg.camera_blackouts), ("imu_gap", cfg.imu_gaps)):
        for lo, hi in intervals:
            if lo >= duration_s:
                raise SimulationError(f"fault {kind}:{lo:g}:{hi:g}: starts after the end of the drive "
                                      f"({duration_s:.1f} s); give times in seconds from its start")
