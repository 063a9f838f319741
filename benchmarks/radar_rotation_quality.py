"""Per-frame accuracy of the radar's own yaw (``network/radar_rotation.py``) against ground truth.

    python benchmarks/radar_rotation_quality.py SEQ [SEQ ...] [--frames 100] [--px 256 --res 0.5]
        [--oxford DIR]

For evenly spaced frames of each simulated drive, the yaw of ``T_k_k1`` [deg/frame] from:

* ``gyro``: the integrated gyro (``network.prior.gyro_rotation_prior``), the reference;
* ``FM 1 pass, raw``: one :func:`spectral_rotation` pass at the gyro yaw on the reader's images
  (ring 2.5 m to the image edge): the measurement before this benchmark existed;
* ``radar_yaw, raw``: :func:`radar_yaw` (3 passes, ring from 15 m) on the reader's images;
* ``radar_yaw, deskewed``: the same on images built with every azimuth moved to the scan's time
  (``polar_to_cartesian_deskewed``) with the motion a live system has: the correlation's
  translation at the gyro yaw and the gyro's yaw rate over the frame;
* ``... drawn turned``: the same, scan k+1 drawn turned by each pass's yaw straight from its polar
  scan (``radar_yaw(draw_k1=...)``) instead of its image turned;
* ``... from 0``: the same started from yaw 0 with 6 passes: no gyro anywhere in it;
* ``... true motion``: deskewed with the ground-truth motion (diagnostic).

Columns: n, mean / std / mean |err| / median |err| [deg/frame], the slope of the measurement against the true
yaw, ``b``: the error's regression coefficient on the squared step [deg/m^2] (the motion
distortion's signature), and for the ``radar_yaw`` rows the NEES (mean of (err/sigma)^2, 1 when
the sigma is right) and the share of errors within 2 sigma (95 % when Gaussian); ms per frame on
this machine, one thread (deskewed rows: the two deskewed conversions included).

``--oxford DIR`` adds the real Oxford Radar RobotCar pairs (k, k+1) and (k, k+2) (no IMU: the
``from 0`` rows only; the motion for the deskew from the raw images' yaw and correlation).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hybrid.checkpoint import load_checkpoint  # noqa: E402
from hybrid.data.dataset import FrameWindowDataset, collate, window_starts  # noqa: E402
from hybrid.data.radar import RadarScan, decode_radar_png, polar_to_cartesian, polar_to_cartesian_deskewed  # noqa: E402
from hybrid.errors import HybridError  # noqa: E402
from hybrid.pipeline.run_sequence import DEFAULT_CHECKPOINT  # noqa: E402
from network.prior import frame_dt_from_stamps, gyro_rotation_prior  # noqa: E402
from network.radar_correlation import MIN_RANGE_M, correlation_translation  # noqa: E402
from network.radar_rotation import radar_yaw, spectral_rotation  # noqa: E402

MAX_SHIFT_M = 12.0  # the shipped model's radar_correlation_max_shift_m
PASSES_FROM_ZERO = 6  # without a gyro the first pass is pulled by a third of the whole yaw


@dataclass
class Series:
    """One method's per-frame yaw [rad], sigma [rad] (NaN: none) and its seconds in all."""

    yaw: list[float] = field(default_factory=list)
    sigma: list[float] = field(default_factory=list)
    seconds: float = 0.0


@dataclass
class DriveResult:
    name: str
    true_yaw: np.ndarray  # (n,) rad
    step_m: np.ndarray  # (n,) planar translation of the frame
    series: dict[str, Series]


def _timed(series: Series, fn) -> float:
    """Runs ``fn() -> yaw`` or ``(yaw, sigma)``, records it and its time in ``series``; the yaw."""
    t0 = time.perf_counter()
    out = fn()
    series.seconds += time.perf_counter() - t0
    yaw, sigma = out if isinstance(out, tuple) else (out, float("nan"))
    series.yaw.append(float(yaw))
    series.sigma.append(float(sigma))
    return float(yaw)


def _deskewed(scan: RadarScan, px: int, res_m: float, t_xy_m: np.ndarray, yaw_rad: float,
              dt_s: float, ref_t_us: int | None = None, output_yaw_rad: float = 0.0) -> torch.Tensor:
    """The scan's image with its azimuths moved to ``ref_t_us`` at the frame's mean motion
    (drawn turned by ``output_yaw_rad``)."""
    v = (float(t_xy_m[0]) / dt_s, float(t_xy_m[1]) / dt_s)
    return torch.from_numpy(polar_to_cartesian_deskewed(scan, px, res_m, v, yaw_rad / dt_s, ref_t_us,
                                                        output_yaw_rad=output_yaw_rad))


def _ry(a: torch.Tensor, b: torch.Tensor, ref: float, res_m: float, max_range_m: float,
        passes: int | None = None) -> tuple[float, float]:
    kw = {} if passes is None else {"passes": passes}
    fit = radar_yaw(a, b, torch.tensor(ref, dtype=torch.float32), res_m, max_range_m, **kw)
    return fit.yaw.item(), fit.sigma.item()


@dataclass
class FramePair:
    """One estimation frame of a simulated drive: its two polar scans, their cartesian images at
    the reader's settings, ``dt`` [s], the ground-truth ``target`` ``[t, rpy]`` and the window
    batch the gyro's yaw comes from."""

    t1_us: int
    scans: tuple[RadarScan, RadarScan]
    images: tuple[torch.Tensor, torch.Tensor]
    dt_s: float
    target: np.ndarray
    batch: dict

    def gyro_yaw(self) -> float:
        """The integrated gyro's yaw of the frame [rad] (radar frame)."""
        b = self.batch
        return gyro_rotation_prior(b["imu"], frame_dt_from_stamps(b["t_us"]), b["R_pose_body"])[0, 0, 2].item()


def frame_pairs(sequence: Path, data_cfg, frames: int | None = None):
    """The frames of ``sequence`` with two usable scans and ground truth: every frame, or about
    ``frames`` of them evenly spaced."""
    ds = FrameWindowDataset([sequence], data_cfg, window=1, stride=1)
    starts = window_starts(ds.frames[0], 1, 1)  # item i is frame starts[i] of the one drive
    for i in range(0, len(ds), 1 if frames is None else max(1, len(ds) // frames)):
        b = collate([ds[i]])
        if not bool(b["radar_valid"].all()) or not torch.isfinite(b["target"]).all():
            continue
        fr, seq = ds.frames[0][starts[i]], ds.sequences[0]
        scans = tuple(decode_radar_png(p, seq.range_res_m, seq.radar_bins) for p in (fr.radar_path0, fr.radar_path1))
        yield FramePair(fr.t1_us, scans, (b["radar"][0, 0, 0], b["radar"][0, 1, 0]),
                        float(b["t_us"][0, 1] - b["t_us"][0, 0]) * 1e-6, b["target"][0, 0].double().numpy(), b)


def measure_drive(sequence: Path, data_cfg, frames: int, px: int, res_m: float) -> DriveResult:
    cfg = dataclasses.replace(data_cfg, radar_cart_px=px, radar_cart_res_m=res_m)
    max_range_m = 0.5 * px * res_m
    names = ["gyro", "FM 1 pass, raw", "radar_yaw, raw", "radar_yaw, deskewed",
             "radar_yaw, deskewed, drawn turned", "radar_yaw, deskewed, from 0",
             "radar_yaw, deskewed, true motion"]
    series = {n: Series() for n in names}
    true_yaw, step = [], []
    for pair in frame_pairs(sequence, cfg, frames):
        p0, p1 = pair.scans
        a, b1 = pair.images
        dt_s, target = pair.dt_s, pair.target
        true_yaw.append(float(target[5]))
        step.append(float(np.hypot(target[0], target[1])))
        yg = _timed(series["gyro"], pair.gyro_yaw)
        _timed(series["FM 1 pass, raw"], lambda: spectral_rotation(
            a, b1, torch.tensor(yg), res_m, MIN_RANGE_M, max_range_m).yaw.item())
        _timed(series["radar_yaw, raw"], lambda: _ry(a, b1, yg, res_m, max_range_m))

        images: list[torch.Tensor] = []
        motion: list[np.ndarray] = []

        def live() -> tuple[float, float]:
            t = correlation_translation(a, b1, torch.tensor(yg), res_m, MIN_RANGE_M, max_range_m,
                                        MAX_SHIFT_M).translation.double().numpy()
            da = _deskewed(p0, px, res_m, t, yg, dt_s)
            db = _deskewed(p1, px, res_m, t, yg, dt_s)
            images.extend((da, db))
            motion.append(t)
            return _ry(da, db, yg, res_m, max_range_m)
        _timed(series["radar_yaw, deskewed"], live)
        da, db = images

        def drawn() -> tuple[float, float]:
            draw = lambda yaw: _deskewed(p1, px, res_m, motion[0], yg, dt_s, output_yaw_rad=yaw)  # noqa: E731
            fit = radar_yaw(da, None, torch.tensor(yg, dtype=torch.float32), res_m, max_range_m, draw_k1=draw)
            return fit.yaw.item(), fit.sigma.item()
        _timed(series["radar_yaw, deskewed, drawn turned"], drawn)
        _timed(series["radar_yaw, deskewed, from 0"],
               lambda: _ry(da, db, 0.0, res_m, max_range_m, PASSES_FROM_ZERO))
        _timed(series["radar_yaw, deskewed, true motion"], lambda: _ry(
            _deskewed(p0, px, res_m, target[:2], target[5], dt_s),
            _deskewed(p1, px, res_m, target[:2], target[5], dt_s), yg, res_m, max_range_m))
    return DriveResult(sequence.name, np.array(true_yaw), np.array(step), series)


def measure_oxford(root: Path, px: int, res_m: float, step: int) -> DriveResult:
    """Real Oxford pairs (k, k + step): radar only, started from yaw 0."""
    from hybrid.data.layouts import open_recording
    from hybrid.data.layouts.base import average_bins
    from hybrid.data.layouts.oxford import ground_truth_pose, read_radar_odometry
    rec = open_recording(root, "oxford")
    gt = read_radar_odometry(rec.ground_truth)
    factor = lambda s: max(1, int(round(res_m / s.range_res_m)))  # noqa: E731 (bins per pixel)
    scans = [average_bins(s, factor(s)) for s in (rec.load(i) for i in range(len(rec)))]
    images = [torch.from_numpy(polar_to_cartesian(s, px, res_m)) for s in scans]
    max_range_m = 0.5 * px * res_m
    names = ["radar_yaw, raw, from 0", "radar_yaw, deskewed, from 0"]
    series = {n: Series() for n in names}
    true_yaw, steps_m = [], []
    for k in range(len(scans) - step):
        j = k + step
        G = ground_truth_pose(gt, int(rec.stamps_us[k]), int(rec.stamps_us[j]))
        true_yaw.append(float(np.arctan2(G[1, 0], G[0, 0])))
        steps_m.append(float(np.hypot(G[0, 2], G[1, 2])))
        dt_s = float(rec.stamps_us[j] - rec.stamps_us[k]) * 1e-6
        raw = _timed(series["radar_yaw, raw, from 0"], lambda: _ry(
            images[k], images[j], 0.0, res_m, max_range_m, PASSES_FROM_ZERO))

        def live() -> tuple[float, float]:
            t = correlation_translation(images[k], images[j], torch.tensor(raw), res_m, MIN_RANGE_M,
                                        max_range_m, MAX_SHIFT_M).translation.double().numpy()
            da = _deskewed(scans[k], px, res_m, t, raw, dt_s, int(rec.stamps_us[k]))
            db = _deskewed(scans[j], px, res_m, t, raw, dt_s, int(rec.stamps_us[j]))
            return _ry(da, db, raw, res_m, max_range_m)
        _timed(series["radar_yaw, deskewed, from 0"], live)
    return DriveResult(f"Oxford {root.name} (k, k+{step})", np.array(true_yaw), np.array(steps_m), series)


def format_table(results: list[DriveResult]) -> str:
    head = ("| drive | method | n | mean [deg] | std [deg] | mean abs [deg] | median abs [deg] | slope | b [deg/m^2] "
            "| NEES | within 2 sigma | ms/frame |")
    lines = [head, "|" + "---|" * 12]
    for r in results:
        t = np.degrees(r.true_yaw)
        for name, s in r.series.items():
            y = np.degrees(np.array(s.yaw))
            e = y - t
            slope = np.polyfit(t, y, 1)[0] if t.std() > 0 else float("nan")
            A = np.stack([np.ones_like(e), r.step_m ** 2, t], 1)
            b = np.linalg.lstsq(A, e, rcond=None)[0][1]
            sig = np.degrees(np.array(s.sigma))
            if np.isfinite(sig).all():
                nees, cover = f"{np.mean((e / sig) ** 2):.2f}", f"{np.mean(np.abs(e) < 2 * sig):.0%}"
            else:
                nees = cover = "–"
            lines.append(f"| {r.name} | {name} | {len(e)} | {e.mean():+.4f} | {e.std():.4f} | "
                         f"{np.abs(e).mean():.4f} | {np.median(np.abs(e)):.4f} | {slope:.3f} | {b:+.4f} | {nees} | {cover} | "
                         f"{1e3 * s.seconds / max(len(e), 1):.0f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequences", nargs="*", type=Path)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--px", type=int, default=256)
    parser.add_argument("--res", type=float, default=0.5)
    parser.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT,
                        help="its data config reads the drives (default: the shipped model)")
    parser.add_argument("--oxford", type=Path, default=None, help="an Oxford Radar RobotCar folder")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        data_cfg = load_checkpoint(args.checkpoint).config.data
        results = [measure_drive(s, data_cfg, args.frames, args.px, args.res) for s in args.sequences]
        if args.oxford is not None:
            results += [measure_oxford(args.oxford, args.px, args.res, step) for step in (1, 2)]
    except HybridError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"Radar yaw vs ground truth, {args.px} px x {args.res} m images")
    print(format_table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
