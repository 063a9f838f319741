"""Per-pair accuracy of the radar front ends on real Oxford Radar RobotCar scans.

    python benchmarks/real_radar_accuracy.py [DIR]    # DIR: ../shared/real-radar/oxford-robotcar-tiny

For every pair of scans, at the native rate (k, k+1) and with every other scan (k, k+2): the
translation error [m] (norm of the planar difference) and the yaw error [deg] of each method's
``T_k_k1`` against the dataset's ground truth (``gt/radar_odometry.csv``, the rows of the pair's
scans composed; ``hybrid.data.layouts.oxford`` states its convention and how it was checked),
and the seconds per pair on this machine (one thread). No IMU exists in this recording.

Methods:

* ``correlation``: the project's correlation prior (``network/radar_correlation.py``) at yaw 0,
  and with a yaw search: the dense correlation's normalised peak over yaws from -3 to 3 deg
  (0.25 deg steps, then 0.05 deg around the best, a parabola through the best three), since no
  gyro gives the yaw here; the translation is the one at the best yaw. Cartesian images: the
  shipped model's 256 px at 0.5 m (the 2.5-64 m ring) and 512 px at 0.25 m (same range).
* ``run-sequence radar-only``: the chain of ``hybrid run-sequence DIR`` on a real-radar folder
  (:class:`hybrid.engine.radar_only.RadarOnlyFrontEnd`: the gyro-free yaw, the correlation at it,
  both on deskewed images), per pair.
* ``radar-icp``, ``kiss-icp``: the project's baselines with their settings, on the polar scans
  (k strongest returns per azimuth). KISS-ICP runs as odometry over the scans of the rate (every
  other scan: the even and the odd scans as two runs); also once with coarser voxels
  (:data:`KISS_VOXEL_M`).
* the shipped network: not run, it cannot go radar-only (its rotation is the gyro's:
  ``pose_prior=imu_radar`` needs ``use_imu``, and its IMU encoder needs samples).

Before a cartesian conversion each run of ``round(res / bin)`` range bins is averaged
(``hybrid.data.layouts.base.average_bins``): the 0.0438 m bins are 6-11 times finer than the
pixels, and a bilinear lookup of single bins keeps their speckle.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hybrid.baselines.kiss_icp import KissIcpConfig, KissRadarOdometry  # noqa: E402
from hybrid.baselines.radar_icp import register_scans, relative_pose_errors  # noqa: E402
from hybrid.data.layouts import open_recording  # noqa: E402
from hybrid.data.layouts.base import average_bins  # noqa: E402
from hybrid.data.layouts.oxford import ground_truth_pose, read_radar_odometry  # noqa: E402
from hybrid.data.radar import RadarScan, polar_to_cartesian  # noqa: E402
from hybrid.engine.radar_only import RadarOnlyFrontEnd  # noqa: E402
from hybrid.geometry import inverse  # noqa: E402
from network.radar_correlation import MIN_RANGE_M, correlation_translation  # noqa: E402

DEFAULT_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "real-radar" / "oxford-robotcar-tiny"
MAX_RANGE_M = 64.0  # the ring the shipped model correlates (its 256 px at 0.5 m)
MAX_SHIFT_M = 12.0  # the shipped model's radar_correlation_max_shift_m
YAW_COARSE_DEG = (3.0, 0.25)  # search half-width, step
YAW_FINE_DEG = (0.25, 0.05)
# KISS-ICP starts from zero velocity; with the defaults its first registration of ~2.4 m of motion
# locks near identity and the constant-velocity prediction never recovers. Coarser voxels widen
# its basin: 1.5 m was the best of five settings (k, min_power, voxel, threshold) tried on these
# same scans, so that row is optimistic.
KISS_VOXEL_M = 1.5
NETWORK_SKIP = ("needs the IMU: the shipped model's rotation is the integrated gyro "
                "(model.pose_prior=imu_radar requires use_imu); this recording has no IMU")

Pairs = list[tuple[int, int]]


@dataclass
class Row:
    method: str
    errors: dict[str, tuple[np.ndarray, np.ndarray, float]]  # rate -> (trans m, yaw deg, s/pair)


def planar(t_xy: np.ndarray, yaw: float) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = t_xy
    return T


def cartesian(scan: RadarScan, px: int, res_m: float) -> torch.Tensor:
    factor = max(1, int(round(res_m / scan.range_res_m)))
    return torch.from_numpy(polar_to_cartesian(average_bins(scan, factor), px, res_m))


def _correlate(a: torch.Tensor, b: torch.Tensor, yaws_rad: np.ndarray, res_m: float):
    yaw = torch.tensor(yaws_rad, dtype=torch.float32)
    n = len(yaws_rad)
    fit = correlation_translation(a.expand(n, -1, -1), b.expand(n, -1, -1), yaw, res_m,
                                  MIN_RANGE_M, MAX_RANGE_M, MAX_SHIFT_M)
    return fit.translation.numpy().astype(float), fit.quality[:, 0].numpy().astype(float)


def correlation_pose(a: torch.Tensor, b: torch.Tensor, res_m: float, search: bool) -> np.ndarray:
    """``T_k_k1`` from the correlation at yaw 0, or at the yaw whose correlation peaks highest."""
    if not search:
        t, _ = _correlate(a, b, np.zeros(1), res_m)
        return planar(t[0], 0.0)
    best = 0.0
    for half, step in (YAW_COARSE_DEG, YAW_FINE_DEG):
        yaws = np.deg2rad(np.rad2deg(best) + np.arange(-half, half + 1e-9, step))
        _, peak = _correlate(a, b, yaws, res_m)
        i = int(np.argmax(peak))
        best = float(yaws[i])
    if 0 < i < len(yaws) - 1:  # parabola through the best three peaks of the fine search
        l, m, r = peak[i - 1], peak[i], peak[i + 1]
        curv = l - 2 * m + r
        if curv < 0:
            best += float(np.clip(0.5 * (l - r) / curv, -0.5, 0.5)) * np.deg2rad(YAW_FINE_DEG[1])
    t, _ = _correlate(a, b, np.array([best]), res_m)
    return planar(t[0], best)


def pairwise(scans: list[RadarScan], pairs: Pairs, fn: Callable[[int, int], np.ndarray]):
    t0 = time.perf_counter()
    T = np.stack([fn(i, j) for i, j in pairs])
    return T, (time.perf_counter() - t0) / len(pairs)


def kiss_pairs(scans: list[RadarScan], step: int, cfg: KissIcpConfig = KissIcpConfig()
               ) -> tuple[np.ndarray, float]:
    """KISS-ICP odometry over scans ``start, start + step, ...`` for each start < step."""
    out, seconds, n = {}, 0.0, 0
    for start in range(step):
        odom = KissRadarOdometry(cfg)
        idx = list(range(start, len(scans), step))
        t0 = time.perf_counter()
        poses = [odom.register(scans[i]) for i in idx]
        seconds += time.perf_counter() - t0
        n += len(idx) - 1
        for a, b, Ta, Tb in zip(idx, idx[1:], poses, poses[1:]):
            out[a] = inverse(Ta) @ Tb
    return np.stack([out[k] for k in sorted(out)]), seconds / max(n, 1)


def evaluate(root: Path) -> tuple[list[Row], dict[str, Pairs], int, dict[str, float]]:
    """Rows of the table, the pairs per rate, the scan count, the mean ground-truth motion [m]."""
    rec = open_recording(root, "oxford")
    gt = read_radar_odometry(rec.ground_truth)
    scans = [rec.load(i) for i in range(len(rec))]
    rates = {"native": [(k, k + 1) for k in range(len(scans) - 1)],
             "every-other": [(k, k + 2) for k in range(len(scans) - 2)]}
    T_gt = {rate: np.empty((len(p), 4, 4)) for rate, p in rates.items()}
    for rate, pairs in rates.items():
        for n, (i, j) in enumerate(pairs):
            G = ground_truth_pose(gt, int(rec.stamps_us[i]), int(rec.stamps_us[j]))
            T_gt[rate][n] = planar(G[:2, 2], float(np.arctan2(G[1, 0], G[0, 0])))

    methods: dict[str, Callable[[str, Pairs], tuple[np.ndarray, float]]] = {}
    for px, res in ((256, 0.5), (512, 0.25)):
        images = [cartesian(s, px, res) for s in scans]
        for search in (False, True):
            name = f"correlation {'yaw search' if search else 'yaw 0'}, {px} px x {res} m"
            methods[name] = (lambda rate, pairs, im=images, r=res, s=search:
                             pairwise(scans, pairs, lambda i, j: correlation_pose(im[i], im[j], r, s)))
    radar_only = RadarOnlyFrontEnd()
    prepared = [radar_only.prepare(s) for s in scans]

    def radar_only_pose(i: int, j: int) -> np.ndarray:
        m = radar_only.measure(i, prepared[i], prepared[j], int(rec.stamps_us[i]), int(rec.stamps_us[j]))
        return planar(np.array([m.x_m, m.y_m]), m.yaw_rad)
    methods["run-sequence radar-only, 512 px x 0.25 m"] = (
        lambda rate, pairs: pairwise(scans, pairs, radar_only_pose))
    methods["radar ICP (IcpConfig defaults)"] = (
        lambda rate, pairs: pairwise(scans, pairs, lambda i, j: register_scans(scans[i], scans[j])))
    methods["KISS-ICP (KissIcpConfig defaults)"] = (
        lambda rate, pairs: kiss_pairs(scans, 1 if rate == "native" else 2))
    methods[f"KISS-ICP voxel_m={KISS_VOXEL_M} (see doc)"] = (
        lambda rate, pairs: kiss_pairs(scans, 1 if rate == "native" else 2,
                                       KissIcpConfig(voxel_m=KISS_VOXEL_M)))

    rows = []
    for name, run in methods.items():
        errors = {}
        for rate, pairs in rates.items():
            T, sec = run(rate, pairs)
            trans, yaw = relative_pose_errors(T, T_gt[rate])
            errors[rate] = (trans, yaw, sec)
        rows.append(Row(name, errors))
    motion = {rate: float(np.linalg.norm(T_gt[rate][:, :2, 3], axis=1).mean()) for rate in rates}
    return rows, rates, len(scans), motion


def format_table(rows: list[Row], rates: dict[str, Pairs], motion: dict[str, float]) -> str:
    head = f"{'method':<40}"
    for rate, pairs in rates.items():
        head += f" | {rate + f' ({len(pairs)} pairs, {motion[rate]:.2f} m)':^40}"
    sub = f"{'':<40}" + " | t mean [m]  t max [m]  yaw [deg]  ms/pair" * len(rates)
    lines = [head, sub]
    for row in rows:
        line = f"{row.method:<40}"
        for rate in rates:
            trans, yaw, sec = row.errors[rate]
            line += f" | {trans.mean():>10.3f} {trans.max():>10.3f} {yaw.mean():>10.3f} {sec * 1e3:>8.0f}"
        lines.append(line)
    lines.append(f"{'shipped network (raci_default.pt)':<40} | skipped: {NETWORK_SKIP}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dir", nargs="?", type=Path,
                        default=Path(os.environ.get("RACI_REAL_RADAR", DEFAULT_DIR.parent)) / "oxford-robotcar-tiny")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    rows, rates, n, motion = evaluate(args.dir)
    print(f"Oxford Radar RobotCar, {n} scans ({args.dir.resolve()}); errors against gt/radar_odometry.csv")
    print(format_table(rows, rates, motion))
    return 0


if __name__ == "__main__":
    sys.exit(main())
