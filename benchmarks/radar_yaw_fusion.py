"""The network's translation with the IMU's rotation only, or with the radar's own yaw as the
factor's rotation, through the same graph (issue "fusion", item 2: measure both).

    OMP_NUM_THREADS=1 python benchmarks/radar_yaw_fusion.py --data data/sim --split test \
        [--checkpoint hybrid/assets/raci_default.pt] [--cache C] [--sigma-scale 1.0] [--sigma-floor-deg 0]

Per drive of the split: the network's relative poses (``hybrid evaluate``'s cache when
``--cache`` is given), and for every frame the radar's own yaw
(:func:`network.radar_rotation.radar_yaw`: deskewed images at the correlation's translation and
the gyro's rate, scan k+1 drawn turned from its polar scan, 3 passes from the gyro's yaw; cached
beside the network's poses). Then the batch graph of the checkpoint twice:

* ``translation only``: the shipped treatment, the factor's rotation loose (it is the gyro's);
* ``radar yaw``: the factor's yaw replaced by the radar's with its sigma (``yaw_sigma`` times
  ``--sigma-scale``, ``--sigma-floor-deg`` added in quadrature), roll and pitch loose
  (0.05 rad), the translation's covariance as the network gives it, no cross terms.

Printed: `2d` t_err [%] / r_err [deg/100 m] of the open loop and both smoothed runs, and the
radar yaw's error per drive: its mean [deg/frame] and its scale (slope of the error against the
true yaw), the two things the graph cannot tell from a gyro bias.
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hybrid.data.radar import polar_to_cartesian_deskewed  # noqa: E402
from hybrid.data.sequence import BoreasSequence, find_sequences  # noqa: E402
from hybrid.evaluation import smooth  # noqa: E402
from hybrid.metrics import evaluate_trajectory  # noqa: E402
from hybrid.pipeline.evaluated_model import EvaluatedModel  # noqa: E402
from hybrid.pipeline.run_sequence import DEFAULT_CHECKPOINT  # noqa: E402
from network.radar_correlation import MIN_RANGE_M, correlation_translation  # noqa: E402
from network.radar_rotation import radar_yaw  # noqa: E402
from radar_rotation_quality import frame_pairs  # noqa: E402  (benchmarks/, the frames of a drive)

TILT_SIGMA_RAD = 0.05


def frame_radar_yaws(seq_path: Path, data_cfg, max_shift_m: float, cache: Path | None) -> dict[int, tuple]:
    """``t1_us -> (yaw, sigma, true yaw)`` [rad] of every frame with two usable scans."""
    out = cache / "radar_yaw" / f"{seq_path.name}.npz" if cache is not None else None
    if out is not None and out.is_file():
        z = np.load(out)
        return {int(t): (y, s, g) for t, y, s, g in zip(z["t1_us"], z["yaw"], z["sigma"], z["true"])}
    px, res = data_cfg.radar_cart_px, data_cfg.radar_cart_res_m
    max_range_m = 0.5 * px * res
    rows = []
    for pair in frame_pairs(seq_path, data_cfg):
        gyro = torch.tensor(pair.gyro_yaw())
        t = correlation_translation(*pair.images, gyro, res, MIN_RANGE_M, max_range_m,
                                    max_shift_m).translation.double().numpy()
        v, w = (t[0] / pair.dt_s, t[1] / pair.dt_s), float(gyro) / pair.dt_s
        scan_k = torch.from_numpy(polar_to_cartesian_deskewed(pair.scans[0], px, res, v, w))

        def draw(yaw: float, scan=pair.scans[1], v=v, w=w) -> torch.Tensor:
            return torch.from_numpy(polar_to_cartesian_deskewed(scan, px, res, v, w, output_yaw_rad=yaw))
        fit = radar_yaw(scan_k, None, gyro.float(), res, max_range_m, draw_k1=draw)
        rows.append((pair.t1_us, fit.yaw.item(), fit.sigma.item(), float(pair.target[5])))
    r = np.array(rows, dtype=float).reshape(-1, 4)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        np.savez(out, t1_us=r[:, 0].astype(np.int64), yaw=r[:, 1], sigma=r[:, 2], true=r[:, 3])
    return {int(t): (y, s, g) for t, y, s, g in r}


def with_radar_yaw(rel, yaws: dict[int, tuple], scale: float, floor_rad: float):
    """``rel`` with each frame's yaw the radar's (its sigma), roll / pitch loose, no cross terms."""
    pose, cov = rel.pose.copy(), rel.cov.copy()
    cov[:, 3:, :] = 0.0
    cov[:, :, 3:] = 0.0
    cov[:, 3, 3] = cov[:, 4, 4] = TILT_SIGMA_RAD ** 2
    cov[:, 5, 5] = 1.0  # a frame without a radar yaw: unmeasured
    for k, f in enumerate(rel.frames):
        if f.t1_us in yaws:
            yaw, sigma, _ = yaws[f.t1_us]
            pose[k, 5] = yaw
            cov[k, 5, 5] = (scale * sigma) ** 2 + floor_rad ** 2
    return dataclasses.replace(rel, pose=pose, cov=cov, rotation_measured=True, planar=True)


def drift(name: str, traj, seq: BoreasSequence, gt) -> tuple[float, float]:
    d = evaluate_trajectory(name, traj, seq.root, seq.calib.T_applanix_radar, ground_truth=gt).to_dict()
    return d["t_err_pct"], d["r_err_deg_per_100m"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--split", default="test")
    parser.add_argument("--checkpoint", default=str(DEFAULT_CHECKPOINT))
    parser.add_argument("--cache", type=Path, default=None)
    parser.add_argument("--sigma-scale", type=float, default=1.0)
    parser.add_argument("--sigma-floor-deg", type=float, default=0.0)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    torch.set_num_threads(1)
    model = EvaluatedModel(args.checkpoint, (), None, "cpu", train_dir=args.data / "train")
    cfg = model.cfg
    print("| drive | open loop | smoothed, translation only | smoothed, radar yaw | radar yaw error: mean [deg/frame] | scale |")
    print("|---|---|---|---|---:|---:|")
    rows = []
    for path in find_sequences(args.data / args.split):
        seq = BoreasSequence(path, cfg.data)
        rel = model.cached_relative_poses(seq, args.cache)
        yaws = frame_radar_yaws(path, cfg.data, cfg.model.radar_correlation_max_shift_m, args.cache)
        base = smooth(seq, rel, cfg.data, cfg.graph, "batch")
        radar = smooth(seq, with_radar_yaw(rel, yaws, args.sigma_scale, np.radians(args.sigma_floor_deg)),
                       cfg.data, cfg.graph, "batch")
        row = (*drift("open_loop", base.open_loop, seq, base.ground_truth),
               *drift("smoothed", base.smoothed, seq, base.ground_truth),
               *drift("smoothed", radar.smoothed, seq, radar.ground_truth))
        y = np.array(list(yaws.values()))
        err = np.degrees(y[:, 0] - y[:, 2])
        slope = np.polyfit(np.degrees(y[:, 2]), err, 1)[0]
        rows.append(row)
        print(f"| {seq.weather} | {row[0]:.2f} / {row[1]:.2f} | {row[2]:.2f} / {row[3]:.2f} | "
              f"{row[4]:.2f} / {row[5]:.2f} | {err.mean():+.4f} | {slope:+.3f} |", flush=True)
    m = np.mean(rows, axis=0)
    print(f"| **mean** | {m[0]:.2f} / {m[1]:.2f} | {m[2]:.2f} / {m[3]:.2f} | {m[4]:.2f} / {m[5]:.2f} | | |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
