"""How well a checkpoint's radar branch matches keypoints between consecutive scans.

    python benchmarks/radar_match_quality.py CHECKPOINT [CHECKPOINT ...] --data data/sim \
        [--split val] [--sequences 2] [--windows 24]

For evenly spaced windows of the first ``--sequences`` sequences of the split, the radar encoder's
keypoints of scan k and their softmax-matcher pseudo-points in scan k+1 are compared with the
true position of each keypoint in scan k+1 (from the ground-truth motion; keypoints that leave
the image are left out). Prints per checkpoint:

* median match error [m] and the share of matches within 1 m, over all keypoints and over the
  quarter with the largest match weights (the ones the weighted SVD relies on);
* the SVD (Kabsch) pose ``[t_x, t_y, yaw]`` against the truth: RMSE and the correlation of t_x,
  next to the spread of the true t_x (an RMSE at the spread means no information).

* the inlier share: matches within ``network.inliers.INLIER_RADIUS_M`` (1 m) of the truth, over
  all keypoints in view, and as the share of the SVD's weight that sits on them (product weights
  of the encoder, after its range mask);
* for a model with ``model.pose_prior=imu_radar``: the share of the inlier classifier's weight on
  true inliers and the RMSE of the prior's translation (the inlier fit at the gyro's yaw) and yaw.

An untrained encoder's pseudo-points fall near the image centre (median error ~50 m at the
default 128 m image); a matcher that works has most strong keypoints within 1 m.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hybrid.data.dataset import FrameWindowDataset, collate  # noqa: E402
from hybrid.errors import HybridError  # noqa: E402
from hybrid.checkpoint import load_model  # noqa: E402
from network.inliers import INLIER_RADIUS_M  # noqa: E402
from network.kabsch import position_in_next_scan  # noqa: E402
from network.prior import frame_dt_from_stamps  # noqa: E402


def match_quality(checkpoint: Path, data: Path, split: str, n_sequences: int, n_windows: int
                  ) -> dict[str, float]:
    model, cfg, _ = load_model(checkpoint)
    if not cfg.model.use_radar:
        raise HybridError(f"{checkpoint}: the model has no radar encoder (model.use_radar=false)")
    if not model.radar_encoder.gives_matches:
        raise HybridError(f"{checkpoint}: its radar encoder ({cfg.model.radar_encoder}) gives no matches")
    if cfg.data.pose_frame.value != "radar":
        raise HybridError(f"{checkpoint}: needs targets in the radar frame (data.pose_frame=radar)")
    split_dir = data / split
    if not split_dir.is_dir():
        raise HybridError(f"{split_dir}: no such split folder")
    seqs = sorted(p for p in split_dir.iterdir() if p.is_dir())[:n_sequences]
    if not seqs:
        raise HybridError(f"{split_dir}: no sequences")
    ds = FrameWindowDataset(seqs, cfg.data)
    if len(ds) == 0:
        raise HybridError(f"{split_dir}: no windows of {cfg.data.window} frames")
    idx = np.unique(np.linspace(0, len(ds) - 1, n_windows).astype(int))
    half_m = 0.5 * cfg.model.radar_px * cfg.model.radar_res_m
    errs, strong, poses, truths = [], [], [], []
    svd_share, clf_share, prior_poses = [], [], []
    with torch.no_grad():
        for start in range(0, len(idx), 4):
            b = collate([ds[int(i)] for i in idx[start:start + 4]])
            enc = model.radar_encoder(b["radar"])
            matches = enc.matches
            truth = b["target"][..., [0, 1, 5]]  # (B, W, 3)
            true_k1 = position_in_next_scan(matches.keypoints_m, truth)
            dist = (matches.pseudo_m - true_k1).norm(dim=-1)  # (B, W, N)
            in_view = (true_k1.abs() < half_m).all(-1)
            weights = matches.weights  # (B, W, N)
            top = weights >= weights.quantile(0.75, dim=-1, keepdim=True)
            errs.append(dist[in_view])
            strong.append(dist[in_view & top])
            poses.append(enc.pose.reshape(-1, 3))
            truths.append(truth.reshape(-1, 3))
            inlier = (dist < INLIER_RADIUS_M) & in_view
            svd_share.append((weights * inlier).sum() / weights.sum().clamp_min(1e-12))
            if hasattr(model, "radar_inliers"):
                out = model(b["radar"], b["camera"], b["imu"], camera_valid=b["camera_valid"],
                            radar_valid=b["radar_valid"], frame_dt_s=frame_dt_from_stamps(b["t_us"]),
                            R_pose_body=b["R_pose_body"])
                prob = torch.sigmoid(out.radar_inlier_logits) * matches.evidence.in_range
                clf_share.append((prob * inlier).sum() / prob.sum().clamp_min(1e-12))
                prior_poses.append(out.prior_pose[..., [0, 1, 5]].reshape(-1, 3))
    err, err_top = torch.cat(errs), torch.cat(strong)
    pose, truth = torch.cat(poses).numpy(), torch.cat(truths).numpy()
    rmse = np.sqrt(np.mean((pose - truth) ** 2, axis=0))
    corr = float(np.corrcoef(pose[:, 0], truth[:, 0])[0, 1]) if pose[:, 0].std() > 0 else float("nan")
    q: dict[str, float] = {}
    if prior_poses:
        prior = torch.cat(prior_poses).numpy()
        prior_rmse = np.sqrt(np.mean((prior - truth) ** 2, axis=0))
        q.update(inlier_weight_share=float(torch.stack(clf_share).mean()),
                 prior_t_rmse_m=float(np.sqrt(prior_rmse[0] ** 2 + prior_rmse[1] ** 2)),
                 prior_yaw_rmse_deg=float(np.degrees(prior_rmse[2])))
    return {
        **q,
        "inlier_share": float((err < INLIER_RADIUS_M).float().mean()),
        "svd_inlier_weight_share": float(torch.stack(svd_share).mean()),
        "svd_t_rmse_m": float(np.sqrt(rmse[0] ** 2 + rmse[1] ** 2)),
        "frames": float(len(pose)),
        "median_err_m": float(err.median()), "within_1m": float((err < 1.0).float().mean()),
        "top_median_err_m": float(err_top.median()), "top_within_1m": float((err_top < 1.0).float().mean()),
        "svd_tx_rmse_m": float(rmse[0]), "svd_ty_rmse_m": float(rmse[1]),
        "svd_yaw_rmse_deg": float(np.degrees(rmse[2])), "svd_tx_corr": corr,
        "true_tx_std_m": float(truth[:, 0].std()),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", type=Path)
    ap.add_argument("--data", type=Path, required=True, help="dataset root with split folders")
    ap.add_argument("--split", default="val")
    ap.add_argument("--sequences", type=int, default=2)
    ap.add_argument("--windows", type=int, default=24)
    ap.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: default)")
    args = ap.parse_args()
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    header = (f"{'checkpoint':<40} {'frames':>6} {'med err m':>9} {'<1 m':>6} {'top med':>8} "
              f"{'top <1 m':>8} {'svd tx rmse':>11} {'ty':>6} {'yaw °':>6} {'tx corr':>7} {'tx std':>6} "
              f"{'svd w on inl':>12} {'clf w on inl':>12} {'prior t rmse':>12} {'prior yaw °':>11}")
    print(header)
    print("-" * len(header))
    for ckpt in args.checkpoints:
        try:
            q = match_quality(ckpt, args.data, args.split, args.sequences, args.windows)
        except HybridError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        print(f"{str(ckpt)[-40:]:<40} {q['frames']:>6.0f} {q['median_err_m']:>9.2f} {q['within_1m']:>6.1%} "
              f"{q['top_median_err_m']:>8.2f} {q['top_within_1m']:>8.1%} {q['svd_tx_rmse_m']:>11.3f} "
              f"{q['svd_ty_rmse_m']:>6.3f} {q['svd_yaw_rmse_deg']:>6.2f} {q['svd_tx_corr']:>7.2f} "
              f"{q['true_tx_std_m']:>6.3f} {q['svd_inlier_weight_share']:>12.1%} "
              f"{q.get('inlier_weight_share', float('nan')):>12.1%} {q.get('prior_t_rmse_m', float('nan')):>12.3f} "
              f"{q.get('prior_yaw_rmse_deg', float('nan')):>11.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
