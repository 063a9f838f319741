"""The strongest returns of a radar scan, the point set both classical baselines register.

For each valid azimuth ``a`` the ``k`` strongest range bins ``b`` inside the range gate whose
power is at least ``min_power`` become points ``(r cos a, r sin a)`` in the radar frame, with
``r = b * res + scan.range_offset_m`` (the cartesian convention of ARCHITECTURE.md); each point
keeps its azimuth's time offset from the scan stamp, so a registration can undo the motion
during the sweep.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid.constants import US_PER_S
from hybrid.data.radar import RadarScan
from hybrid.errors import DataError


@dataclass(frozen=True)
class StrongestReturns:
    """Attributes: xy_m (M, 2) radar-frame positions [m]; dt_s (M,) azimuth stamp minus the scan
    stamp [s]; power (M,) in [0, 1]."""

    xy_m: np.ndarray
    dt_s: np.ndarray
    power: np.ndarray


def strongest_returns(scan: RadarScan, k: int, min_power: int, min_range_m: float,
                      max_range_m: float = float("inf")) -> StrongestReturns:
    """The ``k`` strongest returns per valid azimuth with power >= ``min_power`` (0..255) and
    range in ``[min_range_m, max_range_m]``.

    Raises:
        DataError: the scan has no range bins.
    """
    power = np.asarray(scan.power)
    if power.ndim != 2 or power.shape[1] == 0:
        raise DataError(f"radar scan t={scan.t_us} us: power must be (A, R) with R > 0, got {power.shape}")
    A, R = power.shape
    ranges = np.arange(R) * scan.range_res_m + scan.range_offset_m
    p = power.astype(np.int16)
    p[:, (ranges < min_range_m) | (ranges > max_range_m)] = -1  # outside the gate: never kept
    p[~np.asarray(scan.valid)] = -1
    k = min(k, R)
    idx = np.argpartition(-p, k - 1, axis=1)[:, :k]
    val = np.take_along_axis(p, idx, 1)
    keep = val >= min_power
    rows = np.broadcast_to(np.arange(A)[:, None], idx.shape)[keep]
    r = ranges[idx[keep]]
    az = scan.azimuths_rad[rows]
    return StrongestReturns(
        xy_m=np.stack([r * np.cos(az), r * np.sin(az)], axis=1),
        dt_s=(scan.azimuth_t_us[rows] - scan.t_us).astype(np.float64) / US_PER_S,
        power=val[keep].astype(np.float64) / 255.0)
