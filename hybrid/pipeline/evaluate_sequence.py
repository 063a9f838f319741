"""One model on one sequence in ``hybrid evaluate``: the open-loop, smoothed and smoothed+GNSS
trajectories scored by the result record (``hybrid.metrics``), with the consistency of the
covariances, the frame errors' autocorrelation, plots and trajectory files."""
from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

import numpy as np

from hybrid.config import Config
from hybrid.consistency import frame_error_autocorrelation, pose_consistency, relative_pose_consistency
from hybrid.constants import US_PER_S
from hybrid.data.sequence import BoreasSequence
from hybrid.engine.initial_pose import initial_pose as initial_pose_of
from hybrid.engine.smoothing import GnssOptions, state_stamps
from hybrid.engine.sources import RelativePoses
from hybrid.evaluation import ground_truth_trajectory, smooth, truth_and_open_loop
from hybrid.geometry import inverse
from hybrid.metrics import evaluate_trajectory
from hybrid.pipeline.evaluated_model import EvaluatedModel

log = logging.getLogger(__name__)


def evaluate_sequence(model: EvaluatedModel, seq_path: Path, use_gnss: bool, mode: str = "batch",
                      plot_dir: Path | None = None, cache_dir: Path | None = None,
                      open_loop_only: bool = False, initial_pose: str | None = None,
                      traj_dir: Path | None = None) -> dict[str, Any]:
    """Metrics of one model on one sequence for each trajectory kind
    (:meth:`hybrid.metrics.OdometryResult.to_dict`); with ``plot_dir``, also
    ``<sequence>_trajectories.png`` and (network models) ``<sequence>_masks.png`` there; with
    ``cache_dir``, the relative poses are cached there (see :meth:`EvaluatedModel.cached_relative_poses`);
    with ``open_loop_only``, no smoothing (the open-loop row only); with ``traj_dir``, each
    trajectory's files there (:meth:`~hybrid.metrics.OdometryResult.write_trajectories`)."""
    seq = BoreasSequence(seq_path, model.cfg.data)
    if model.name == "imu":
        return _evaluate_imu_only(seq, model.cfg, traj_dir)
    rel = dataclasses.replace(model.cached_relative_poses(seq, cache_dir), **model.measured())
    runs = {}
    start = None if initial_pose in (None, "gnss") else initial_pose
    if open_loop_only:
        gt, open_loop = truth_and_open_loop(seq, rel, initial_pose_of(start))
    else:
        runs["smoothed"] = smooth(seq, rel, model.cfg.data, model.cfg.graph, mode, initial=start)
        if use_gnss and (seq.gnss() is not None or seq.has_poses("radar")):
            runs["smoothed_gnss"] = smooth(seq, rel, model.cfg.data, model.cfg.graph, mode,
                                           gnss=GnssOptions(rate_hz=1.0, sigma_m=1.5),
                                           initial=initial_pose)
        gt, open_loop = runs["smoothed"].ground_truth, runs["smoothed"].open_loop
    if plot_dir is not None:
        _plot(plot_dir, model.name, seq, rel, gt, open_loop, runs)

    def record(name: str, traj, stats: dict[str, Any]) -> dict[str, Any]:
        res = evaluate_trajectory(name, traj, seq.root, seq.calib.T_applanix_radar,
                                  ground_truth=gt, stats=stats)
        if traj_dir is not None:
            res.write_trajectories(traj_dir)
        return res.to_dict()

    if gt is None:
        log.warning("%s: no ground truth (applanix/radar_poses.csv): no error can be computed",
                    seq.name)
        record("open_loop", open_loop, {})
        for name, run in runs.items():
            record(name, run.smoothed, {})
        return {"sequence": seq.name, "weather": seq.weather, "length_m": open_loop.path_length_m(),
                "ground_truth": False}
    gt_body = gt.T_world_sensor @ inverse(seq.calib.T_applanix_radar)
    out: dict[str, Any] = {"sequence": seq.name, "weather": seq.weather,
                           "length_m": gt.path_length_m(),
                           "open_loop": record("open_loop", open_loop,
                                               relative_pose_consistency(rel, model.cfg.graph))}
    if rel.frames:  # how correlated the frame errors are (for graph.learned_error_correlation)
        acf = frame_error_autocorrelation(rel, model.cfg.graph)
        out["open_loop"]["error_acf"] = [None if not np.isfinite(a) else float(a) for a in acf]
        out["open_loop"]["frame_dt_s"] = float(np.median([(f.t1_us - f.t0_us) / US_PER_S for f in rel.frames]))
    for name, run in runs.items():
        stats = pose_consistency(run.smoothed_result, gt_body)
        if run.gnss_fixes:  # fixes the innovation gate kept out (graphs/gnss_gate.py)
            stats["gnss_fixes"], stats["gnss_rejected"] = len(run.gnss_fixes), run.smoothed_result.gnss_rejected
        out[name] = record(name, run.smoothed, stats)
    return out


def _evaluate_imu_only(seq: BoreasSequence, cfg: Config, traj_dir: Path | None = None
                       ) -> dict[str, Any]:
    """IMU dead reckoning: an open-loop trajectory only (nothing to smooth it with)."""
    from hybrid.baselines.imu_dead_reckoning import imu_dead_reckoning
    from hybrid.data.frames import build_frames

    if not seq.has_poses("radar"):  # dead reckoning starts from the true state
        log.warning("%s: baseline:imu needs the ground-truth initial state: skipped", seq.name)
        return {"sequence": seq.name, "weather": seq.weather, "length_m": None, "ground_truth": False}
    frames = build_frames(seq, cfg.data)
    stamps = state_stamps(frames)
    gt = ground_truth_trajectory(seq, stamps, "radar")
    est = imu_dead_reckoning(seq, stamps, cfg.graph)
    res = evaluate_trajectory("open_loop", est, seq.root, seq.calib.T_applanix_radar,
                              ground_truth=gt)
    if traj_dir is not None:
        res.write_trajectories(traj_dir)
    return {"sequence": seq.name, "weather": seq.weather, "length_m": gt.path_length_m(),
            "open_loop": res.to_dict()}


def _plot(plot_dir: Path, model_name: str, seq: BoreasSequence, rel: RelativePoses, gt, open_loop,
          runs: dict[str, Any]) -> None:
    """``<sequence>_trajectories.png`` and, where the front end has masks, ``<sequence>_masks.png``."""
    from hybrid.pipeline import plots

    shown = {"ground truth": gt} if gt is not None else {}
    shown["open loop"] = open_loop
    if "smoothed" in runs:
        shown["smoothed"] = runs["smoothed"].smoothed
    if "smoothed_gnss" in runs:
        shown["smoothed + GNSS"] = runs["smoothed_gnss"].smoothed
    plots.plot_trajectories(plot_dir / f"{seq.name}_trajectories.png", shown,
                            title=f"{model_name}: {seq.name} ({seq.weather})")
    if rel.masks:
        t_s = (np.array([f.t0_us for f in rel.frames]) - rel.frames[0].t0_us) / US_PER_S
        plots.plot_masks(plot_dir / f"{seq.name}_masks.png", rel.masks, t_s, rel.flags)
