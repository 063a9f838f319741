"""Per-frame accuracy of the radar correlation prior (``network/radar_correlation.py``).

    python benchmarks/radar_correlation_quality.py SEQ [SEQ ...] [--checkpoint CKPT] [--frames 120]

For evenly spaced frames of each drive: the translation of the scans' correlation at the
integrated gyro's yaw (what the ``imu_radar`` prior with ``radar_prior_translation=correlation``
feeds the pose head) against the ground-truth ``T_k_k1`` in the radar frame, and the gyro yaw's
error. Prints mean / std / max of the x (forward) and y (right) errors [m], the yaw error's std
[deg], the mean quality numbers and the correlation's cost [ms/frame] on this machine. The image
sizes and the range come from the checkpoint's config (default: the shipped one).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hybrid.checkpoint import load_checkpoint  # noqa: E402
from hybrid.data.dataset import FrameWindowDataset, collate  # noqa: E402
from hybrid.errors import HybridError  # noqa: E402
from hybrid.pipeline.run_sequence import DEFAULT_CHECKPOINT  # noqa: E402
from network.prior import frame_dt_from_stamps, gyro_rotation_prior  # noqa: E402
from network.radar_correlation import model_correlation  # noqa: E402


def measure(sequence: Path, cfg, frames: int) -> dict[str, np.ndarray | float]:
    ds = FrameWindowDataset([sequence], cfg.data, window=1, stride=1)
    rows, seconds = [], 0.0
    for i in range(0, len(ds), max(1, len(ds) // frames)):
        b = collate([ds[i]])
        if not bool(b["radar_valid"].all()) or not torch.isfinite(b["target"]).all():
            continue
        yaw = gyro_rotation_prior(b["imu"], frame_dt_from_stamps(b["t_us"]), b["R_pose_body"])[0, 0, 2]
        t0 = time.perf_counter()
        fit = model_correlation(cfg.model, b["radar"][0, 0, 0], b["radar"][0, 1, 0], yaw)
        seconds += time.perf_counter() - t0
        target = b["target"][0, 0].numpy()
        rows.append(np.r_[fit.translation.numpy() - target[:2], np.degrees(yaw.item() - target[5]),
                          fit.quality.numpy()])
    r = np.asarray(rows)
    return {"n": len(r), "err_xy": r[:, :2], "yaw_deg": r[:, 2], "quality": r[:, 3:],
            "ms": 1e3 * seconds / max(len(r), 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequences", type=Path, nargs="+")
    ap.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT)
    ap.add_argument("--frames", type=int, default=120, help="frames per drive, evenly spaced")
    args = ap.parse_args()
    torch.set_num_threads(1)
    try:
        cfg = load_checkpoint(args.checkpoint).config
        print("| drive | frames | x err mean / std / max [m] | y err mean / std / max [m] | gyro yaw err std [deg] "
              "| peak | peak ratio | curvature sigma [m] | ms/frame |")
        print("|---|---:|---|---|---:|---:|---:|---:|---:|")
        for seq in args.sequences:
            m = measure(seq, cfg, args.frames)
            ex, ey = m["err_xy"][:, 0], m["err_xy"][:, 1]
            q = m["quality"].mean(0)
            print(f"| {seq.name} | {m['n']} | {ex.mean():+.3f} / {ex.std():.3f} / {np.abs(ex).max():.3f} | "
                  f"{ey.mean():+.3f} / {ey.std():.3f} / {np.abs(ey).max():.3f} | {m['yaw_deg'].std():.4f} | "
                  f"{q[0]:.2f} | {q[1]:.2f} | {q[2]:.2f} | {m['ms']:.1f} |")
    except HybridError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
