"""Validation numbers of a training run: the open-loop trajectory of each validation sequence
scored by the same result record users get (``hybrid.metrics.evaluate_trajectory`` under
``hybrid.metrics.HEADLINE``), plus per-frame RMSEs that are defined even on drives shorter than
the shortest KITTI segment. The full trainer and the heads stage share them; :func:`score`
picks the best epoch."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from hybrid.config import Config
from hybrid.data.frames import EstimationFrame
from hybrid.data.sequence import BoreasSequence
from hybrid.engine.inference import compose_open_loop, predict_sequence
from hybrid.metrics import HEADLINE, evaluate_trajectory

SUMMARY_KEYS = ("frame_t_rmse_m", "frame_r_rmse_deg", "t_err_pct", "r_err_deg_per_100m")


def sequence_entry(path: Path, frames: list[EstimationFrame], pose: np.ndarray, cfg: Config
                   ) -> dict[str, Any]:
    """One validation sequence: ``pose`` (N, 6) ``[t, r]`` of its ``frames`` (with targets)."""
    traj = compose_open_loop(frames, pose)
    targets = np.stack([f.target for f in frames])
    entry: dict[str, Any] = {
        "sequence": path.name,
        "frame_t_rmse_m": float(np.sqrt(np.mean(np.sum((pose[:, :3] - targets[:, :3]) ** 2, axis=1)))),
        "frame_r_rmse_deg": float(np.degrees(np.sqrt(np.mean(np.sum((pose[:, 3:] - targets[:, 3:]) ** 2,
                                                                    axis=1))))),
    }
    res = evaluate_trajectory("open_loop", traj, path, BoreasSequence(path, cfg.data).calib.T_applanix_radar,
                              frame=cfg.data.pose_frame.value).kitti(HEADLINE)
    if res is not None:  # None: no ground truth, or not longer than 100 m
        entry.update(t_err_pct=res.t_err_pct, r_err_deg_per_100m=res.r_err_deg_per_100m)
    return entry


def summarise(per_seq: list[dict[str, Any]]) -> dict[str, Any]:
    """Means over the sequences that define each number."""
    out: dict[str, Any] = {"sequences": per_seq}
    for key in SUMMARY_KEYS:
        vals = [e[key] for e in per_seq if key in e]
        if vals:
            out[key] = float(np.mean(vals))
    return out


def validate(model, cfg: Config, sequences: list[Path], device) -> dict[str, Any]:
    """KITTI drift of the open-loop trajectory on each validation sequence, under the Boreas
    protocol ``hybrid.metrics.HEADLINE`` (``run-sequence``'s and ``hybrid metrics``' definition),
    and the mean per-frame translation / rotation RMSE (defined even for sequences shorter than
    100 m)."""
    per_seq = []
    for path in sequences:
        pred = predict_sequence(model, path, cfg.data, device, chunk=cfg.train.val_chunk)
        per_seq.append(sequence_entry(path, pred.frames, pred.pose, cfg))
    return summarise(per_seq)


def score(val: dict[str, Any], train_loss: float) -> float:
    """Model selection: validation KITTI t_err if defined, else frame RMSE, else train loss."""
    for key in ("t_err_pct", "frame_t_rmse_m"):
        if key in val and math.isfinite(val[key]):
            return float(val[key])
    return train_loss
