"""``hybrid run-sequence DIR`` on a real-radar layout folder: a radar-only run.

``DIR`` is a folder of :mod:`hybrid.data.layouts` (Oxford, MulRan, RADIATE, Boreas radar
scans), not a Boreas sequence (``applanix/``, ``calib/``): it holds scans and stamps, at most a
ground-truth file. Nothing else is there, so the run is radar-only
(:mod:`hybrid.engine.radar_only`): the gyro-free yaw and the correlation's translation per
consecutive pair, the graph with between factors only, poses in the radar frame.

Outputs in ``OUT/`` (staged and moved in under ``OUT``'s lock, :class:`hybrid.outdir.RunOutputs`):
``metrics.json`` (the pairs' measurements; with the dataset's ground truth, Oxford's
``gt/radar_odometry.csv``, the per-pair translation and yaw errors (mean, max) and the ATE of
the open-loop and the smoothed trajectories; elsewhere a line that there is no ground truth);
``trajectories/{open_loop,smoothed}_radar.{tum,txt}`` (TUM and KITTI, the first scan's radar
frame), ``trajectories/ground_truth_radar.{tum,txt}`` (Oxford: its rows composed),
``trajectories/smoothed_cov.csv``; ``config.yaml``; ``plots/trajectories.png`` (top-down).
"""
from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from graphs.config import SolverKind
from hybrid.data.layouts import open_recording
from hybrid.data.layouts.base import RadarRecording
from hybrid.engine.radar_only import (RADAR_ONLY_SIGMAS, RadarOnlyEstimate, compose,
                                      estimate_radar_only, planar_pose)
from hybrid.errors import ConfigError, DataError
from hybrid.outdir import RunOutputs, check_output_dir, remove_stale_temps, write_output_text
from hybrid.pipeline import plots
from hybrid.pipeline.run_sequence import RUN_OUTPUTS, RunSummary, write_cov_csv
from hybrid.trajectory import Trajectory, as_text, write_kitti, write_tum
from hybrid.trajectory_errors import ate

log = logging.getLogger(__name__)

FRONT_END = "radar-only (gyro-free yaw + correlation translation, deskewed)"
NO_GT = "no ground truth in this recording: no error can be computed"
SMOOTHED_NOTE = ("between factors only (no IMU, no GNSS): one measurement per state, so the "
                 "smoothed poses are the composed measurements")
BOREAS_SEQUENCE_DIRS = ("applanix", "calib")


def radar_only_requested(sequence: str | Path | None, layout: str | None) -> bool:
    """Whether ``run-sequence`` reads ``sequence`` as a real-radar layout folder: ``--layout``
    given, or an existing folder that is neither a Boreas sequence (``applanix/``, ``calib/``)
    nor a ROS 2 bag."""
    if layout is not None:
        return True
    if sequence is None or not Path(sequence).is_dir():
        return False
    from hybrid.ros.bag import is_bag

    root = Path(sequence)
    return not any((root / d).is_dir() for d in BOREAS_SEQUENCE_DIRS) and not is_bag(root)


def check_no_sensor_options(root: Path, options: dict[str, Any]) -> None:
    """A radar-only run has one front end and no IMU, GNSS, calibration or camera to replay.

    Raises:
        ConfigError: one line naming the options given that need what the folder lacks.
    """
    given = [name for name, value in options.items() if value not in (None, False)]
    if given:
        raise ConfigError(f"{root}: a radar-only folder (no IMU, camera or calibration) takes no "
                          f"{', '.join(given)}")


def ground_truth_relative(rec: RadarRecording) -> list[np.ndarray] | None:
    """The dataset's ``T_k_k1`` (4, 4) of every consecutive pair, None without ground truth."""
    if rec.ground_truth is None or rec.layout != "oxford":
        return None
    from hybrid.data.layouts.oxford import ground_truth_pose, read_radar_odometry

    gt = read_radar_odometry(rec.ground_truth)
    out = []
    for t0, t1 in zip(rec.stamps_us[:-1], rec.stamps_us[1:]):
        G = ground_truth_pose(gt, int(t0), int(t1))
        out.append(planar_pose(G[0, 2], G[1, 2], float(np.arctan2(G[1, 0], G[0, 0]))))
    return out


def trajectory_errors(traj: Trajectory, gt_rel: list[np.ndarray], gt: Trajectory) -> dict[str, Any]:
    """Per-pair planar errors of ``traj``'s consecutive poses against the ground truth's (mean,
    max of the translation difference's norm [m] and |yaw difference| [deg]) and the ATE."""
    from hybrid.baselines.radar_icp import relative_pose_errors

    trans, yaw = relative_pose_errors(traj.relative_poses(), np.stack(gt_rel))
    a = ate(gt, traj)
    return {"pair_translation_error_m": {"mean": float(trans.mean()), "max": float(trans.max())},
            "pair_yaw_error_deg": {"mean": float(yaw.mean()), "max": float(yaw.max())},
            "pair_translation_errors_m": [float(v) for v in trans],
            "pair_yaw_errors_deg": [float(v) for v in yaw],
            "ate_rmse_m": a.rmse_m, "ate_rmse_anchored_m": a.rmse_anchored_m,
            "path_length_m": traj.path_length_m()}


def run_metrics(rec: RadarRecording, est: RadarOnlyEstimate, gt_rel, gt, mode: str) -> dict[str, Any]:
    """metrics.json: the run, its pairs, each trajectory's errors (or that there are none)."""
    n = len(est.pairs)
    metrics: dict[str, Any] = {
        "sequence": rec.root.name, "layout": rec.layout, "variant": rec.variant,
        "front_end": FRONT_END, "mode": mode, "scans": len(rec), "frames": n,
        "missing_sensors": ["IMU", "camera", "calibration"], "pose_frame": "radar",
        "sigmas_t_x_y_z_m_roll_pitch_yaw_rad": [float(v) for v in RADAR_ONLY_SIGMAS],
        "smoothed_note": SMOOTHED_NOTE, "ground_truth": gt is not None,
        "path_length_m": (gt or est.open_loop).path_length_m(),
        "front_end_ms_per_pair": 1e3 * est.front_end_seconds / n,
        "graph_ms_per_frame": 1e3 * est.graph_seconds / n,
        "gaps": [{"pair": k, "scan_periods": p} for k, p in est.gaps],
        "pairs": [{"k": p.k, "t0_us": p.t0_us, "t1_us": p.t1_us, "x_m": p.x_m, "y_m": p.y_m,
                   "yaw_deg": float(np.degrees(p.yaw_rad)),
                   "yaw_fit_sigma_deg": float(np.degrees(p.yaw_fit_sigma_rad))} for p in est.pairs],
    }
    for name, traj in (("open_loop", est.open_loop), ("smoothed", est.smoothed)):
        metrics[name] = (trajectory_errors(traj, gt_rel, gt) if gt is not None
                         else {"error": NO_GT, "path_length_m": traj.path_length_m()})
    return metrics


def write_outputs(stage: Path, rec: RadarRecording, est: RadarOnlyEstimate, gt: Trajectory | None,
                  metrics: dict[str, Any], cfg) -> list[Path]:
    """Trajectories (TUM with its frame, KITTI), covariances, metrics, config, the plot."""
    from hybrid.configio import to_yaml

    traj_dir = stage / "trajectories"
    shown = {"open loop": est.open_loop, "smoothed": est.smoothed}
    if gt is not None:
        shown = {"ground truth": gt, **shown}
    named = {"open_loop": est.open_loop, "smoothed": est.smoothed,
             **({"ground_truth": gt} if gt is not None else {})}
    files: list[Path] = []
    for name, traj in named.items():
        tum = as_text(write_tum, traj, frame="radar")
        files.append(write_output_text(traj_dir / f"{name}_radar.tum", tum))
        files.append(write_output_text(traj_dir / f"{name}_radar.txt", as_text(write_kitti, traj)))
    files.append(write_cov_csv(traj_dir / "smoothed_cov.csv", est.result.t_us, est.result.cov_rot_trans))
    files.append(write_output_text(stage / "metrics.json", json.dumps(metrics, indent=2)))
    files.append(write_output_text(stage / "config.yaml", to_yaml(cfg)))
    files.append(plots.plot_radar_frame_trajectories(
        stage / "plots" / "trajectories.png", shown,
        f"{rec.root.name} ({rec.layout}), radar only, {len(rec)} scans"))
    return files


def format_table(rec: RadarRecording, metrics: dict[str, Any], out_dir: Path) -> str:
    """The lines ``run-sequence`` prints."""
    lines = [f"{rec.root.name} ({rec.layout}), {metrics['frames']} pairs of {metrics['scans']} "
             f"scans, {metrics['path_length_m']:.1f} m, radar only, mode {metrics['mode']}", ""]
    if not metrics["ground_truth"]:
        lines.append(NO_GT)
    else:
        lines.append(f"{'trajectory':<12} {'t mean [m]':>10} {'t max [m]':>10} {'yaw mean [deg]':>15} "
                     f"{'yaw max [deg]':>14} {'ATE [m]':>8}")
        for name in ("open_loop", "smoothed"):
            m = metrics[name]
            lines.append(f"{name:<12} {m['pair_translation_error_m']['mean']:>10.3f} "
                         f"{m['pair_translation_error_m']['max']:>10.3f} "
                         f"{m['pair_yaw_error_deg']['mean']:>15.3f} {m['pair_yaw_error_deg']['max']:>14.3f} "
                         f"{m['ate_rmse_m']:>8.3f}")
    lines += ["", f"smoothed: {SMOOTHED_NOTE}", f"written to {out_dir}"]
    return "\n".join(lines)


def run_radar_only(sequence: str | Path, layout: str | None, out_dir: str | Path, mode: str,
                   config_path: str | Path | None = None, overrides: tuple[str, ...] = ()) -> RunSummary:
    """Read ``sequence`` with its layout, run the radar-only estimate, write and plot it."""
    from hybrid.checkpoint import effective_config

    root = Path(sequence)
    rec = open_recording(root, layout)  # one line naming what each layout misses
    if len(rec) < 2:
        raise DataError(f"{root}: {len(rec)} scan ({rec.layout}); radar-only odometry needs at least 2")
    cfg = effective_config(None, config_path, overrides)
    out_dir = check_output_dir(out_dir)
    log.info("no IMU, camera or calibration in %s: radar-only", root)
    gt_rel = ground_truth_relative(rec)
    with RunOutputs(out_dir, RUN_OUTPUTS, inputs=(config_path,), command="run-sequence") as outputs:
        solver = SolverKind.BATCH if mode == "batch" else SolverKind.INCREMENTAL
        est = estimate_radar_only(rec, graph_cfg=cfg.graph, solver=solver)
        if est.gaps:
            log.warning("%s: %s: measured across the gap with the stamps' dt", root, "; ".join(
                f"scans {k} -> {k + 1} are {p:.1f} scan periods apart" for k, p in est.gaps))
        gt = None if gt_rel is None else compose(rec.stamps_us, gt_rel)
        metrics = run_metrics(rec, est, gt_rel, gt, mode)
        for folder in (out_dir, out_dir / "trajectories", out_dir / "plots"):  # a killed run's temps
            remove_stale_temps(folder)
        files = [outputs.final(f) for f in write_outputs(outputs.stage, rec, est, gt, metrics, cfg)]
        outputs.commit()
    return RunSummary(metrics=metrics, table=format_table(rec, metrics, out_dir), out_dir=out_dir,
                      files=files)
