"""``hybrid run-sequence``: network -> open-loop and smoothed trajectories -> metrics and plots.

Without a sequence argument it simulates the embedded default sequence (seeded, so always the
same) into ``OUT/default-sequence/`` and runs the shipped checkpoint on it.

Outputs in ``OUT/`` (written into a staging folder inside ``OUT`` and moved in when the run has
produced all of them, under ``OUT``'s lock; only files of hybrid's manifest are replaced,
:class:`hybrid.outdir.RunOutputs`):
``metrics.json`` (one :meth:`hybrid.metrics.OdometryResult.to_dict` per trajectory: the
``kitti_2d`` and ``kitti_3d`` protocols, ATE, NEES); ``trajectories/`` with, per trajectory
(``open_loop``, ``smoothed``, ``smoothed_gnss``), ``<name>_radar.{txt,tum}`` as estimated (radar
frame, radar stamps), ``kitti_2d/<name>_radar.*`` and ``kitti_3d/<name>_applanix.*`` (the poses
each protocol scores), each with its ground truth under ``gt/`` of the same folder and name
(:meth:`~hybrid.metrics.OdometryResult.write_trajectories`); ``trajectories/smoothed_cov.csv`` (t_us + row-major 6x6 marginal
covariance, GTSAM order ``[rot_x, rot_y, rot_z, t_x, t_y, t_z]``, body frame);
``plots/trajectories.png``, ``segment_errors.png``, ``attention_masks.png``,
``covariance_ellipses.png``; with ``rerun_path``, a Rerun recording there (:mod:`hybrid.viewer`).
"""
from __future__ import annotations

import contextlib
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybrid import viewer
from hybrid.consistency import pose_consistency, relative_pose_consistency
from hybrid.constants import US_PER_S
from hybrid.data.sequence import BoreasSequence
from hybrid.engine.inference import resolve_device
from hybrid.errors import CheckpointError, ConfigError, DataError
from hybrid.evaluation import anchor_to_ground_truth, ground_truth_trajectory
from hybrid.geometry import inverse
from hybrid.metrics import evaluate_trajectory
from hybrid.outdir import RunOutputs, check_output_dir, remove_stale_temps, write_output_text
from hybrid.pipeline import plots
from hybrid.report import format_comparison

log = logging.getLogger(__name__)

ASSETS = Path(__file__).resolve().parents[1] / "assets"
DEFAULT_CHECKPOINT = ASSETS / "raci_default.pt"
# The embedded default: a 500 m procedural drive (turns, a roundabout, stops; ~54 s, ~215
# radar frames) in snow. Procedural seed 11 is not in any split of configs/sim/default.yaml, so
# the shipped model has never seen this route.
DEFAULT_TRAJECTORY = "procedural:500"
DEFAULT_WEATHER = "snow"
DEFAULT_SEED = 11
DEFAULT_SEQUENCE_DIR = "default-sequence"
NO_GT = "no ground truth (applanix/radar_poses.csv): no error can be computed"
# Every file a run may write (relative to OUT): the earlier run's files of these names that this
# run does not write are removed when it moves its own in, so the two never stand side by side.
_TRAJ_NAMES = ("open_loop", "smoothed", "smoothed_gnss")
RUN_OUTPUTS = ("metrics.json", "config.yaml",
               *(f"trajectories/{sub}{n}_{frame}{ext}"
                 for n in _TRAJ_NAMES for ext in (".txt", ".tum")
                 for sub, frame in (("", "radar"), ("gt/", "radar"), ("kitti_2d/", "radar"),
                                    ("kitti_2d/gt/", "radar"), ("kitti_3d/", "applanix"),
                                    ("kitti_3d/gt/", "applanix"))),
               "trajectories/smoothed_cov.csv", "trajectories/smoothed_gnss_cov.csv",
               # a radar-only run's ground truth (hybrid.pipeline.radar_only_run)
               "trajectories/ground_truth_radar.tum", "trajectories/ground_truth_radar.txt",
               *(f"plots/{p}.png" for p in ("trajectories", "segment_errors", "attention_masks",
                                            "covariance_ellipses")))


@dataclass
class RunSummary:
    """What ``run-sequence`` printed and wrote."""

    metrics: dict[str, Any]
    table: str
    out_dir: Path
    files: list[Path] = field(default_factory=list)


def write_cov_csv(path: Path, t_us: np.ndarray, cov: np.ndarray) -> Path:
    comps = ["rot_x", "rot_y", "rot_z", "t_x", "t_y", "t_z"]
    header = "t_us," + ",".join(f"c_{a}_{b}" for a in comps for b in comps)
    lines = [header] + [f"{int(t)}," + ",".join(f"{v:.9g}" for v in c.ravel())
                        for t, c in zip(t_us, cov)]
    return write_output_text(path, "\n".join(lines) + "\n")


def _check_gnss_usable(seq: BoreasSequence) -> None:
    """``--gnss`` needs fixes during the drive: from ``gnss.csv``, else derived from ground truth.

    Raises:
        DataError: ``gnss.csv`` holds no fix inside the radar's time span, or there is neither
            the file nor ground truth to derive fixes from.
    """
    fixes = seq.gnss()
    if fixes is None:
        if not seq.has_poses("radar"):
            raise DataError(f"{seq.gnss_path}: --gnss, but the file is missing and there is no ground "
                            "truth (applanix/radar_poses.csv) to derive fixes from")
        return
    t0, t1 = int(seq.radar_stamps_us[0]), int(seq.radar_stamps_us[-1])
    inside = int(((fixes.t_us >= t0) & (fixes.t_us <= t1)).sum())
    if inside < 2:
        raise DataError(f"{seq.gnss_path}: --gnss, but the file holds {inside} fix(es) within the "
                        f"radar's [{t0}, {t1}] µs ({len(fixes.t_us)} in all); need at least 2")


def default_sequence(out_dir: Path) -> Path:
    """Simulate (once; deterministic) the embedded default sequence under ``out_dir``."""
    from hybrid.sim.config import SimConfig
    from hybrid.sim.writer import sequence_name, simulate_sequence

    parent = out_dir / DEFAULT_SEQUENCE_DIR
    existing = parent / sequence_name(DEFAULT_TRAJECTORY, DEFAULT_WEATHER, DEFAULT_SEED)
    if (existing / "applanix").is_dir():
        return existing
    log.info("simulating the default sequence (%s, %s, seed %d) into %s", DEFAULT_TRAJECTORY,
             DEFAULT_WEATHER, DEFAULT_SEED, parent)
    return simulate_sequence(parent, DEFAULT_TRAJECTORY, DEFAULT_WEATHER, DEFAULT_SEED,
                             SimConfig())


def run_sequence(sequence: str | Path | None = None, checkpoint: str | Path | None = None,
                 out_dir: str | Path = "out/run-sequence", mode: str = "batch",
                 use_gnss: bool = False, overrides: tuple[str, ...] = (),
                 config_path: str | Path | None = None, device: str | None = None,
                 progress: bool = True, initial_pose: str | None = None,
                 rerun_path: str | Path | None = None,
                 front_end: str | Path | None = None, calib_dir: str | Path | None = None,
                 odometry_bag: str | Path | None = None, layout: str | None = None) -> RunSummary:
    """Replay one sequence through the engine (front end, bridge, graph); smooth; evaluate where
    ground truth exists; write, plot (and, with ``rerun_path``, record for the Rerun viewer).

    ``front_end``: a name of :data:`hybrid.front_ends.REGISTRY` (``radar-icp``, ``kiss-icp``,
    ``correlation``) or a checkpoint; ``checkpoint`` is the same (the older name); default: the
    shipped checkpoint. ``initial_pose``: the first body pose
    (:func:`hybrid.engine.initial_pose.initial_pose`: ``identity`` by default, ``gnss``, or 12
    numbers). Without ground truth the trajectories are written in that frame and metrics.json
    says that no error can be computed. A ROS bag ``sequence`` is read in place (nothing is
    written beside it) with the effective config's ``ros:`` topics (``calib_dir``: the calibration of a bag that carries none);
    ``odometry_bag``: the smoothed poses also written there as ``nav_msgs/Odometry``.
    A real-radar layout folder (``layout`` given, or a folder that is neither a Boreas sequence
    nor a bag) is a radar-only run (:mod:`hybrid.pipeline.radar_only_run`).
    """
    from hybrid.front_ends import resolve_front_end
    from hybrid.pipeline import radar_only_run

    if layout is not None and sequence is None:
        raise ConfigError(f"--layout {layout}: give the radar folder to read")
    if radar_only_run.radar_only_requested(sequence, layout):
        radar_only_run.check_no_sensor_options(Path(sequence), {
            "--front-end": front_end, "--checkpoint": checkpoint, "--gnss": use_gnss,
            "--initial-pose": initial_pose, "--rerun": rerun_path, "--calib": calib_dir,
            "--odometry-bag": odometry_bag})
        return radar_only_run.run_radar_only(sequence, layout, out_dir, mode, config_path, overrides)

    if rerun_path is not None:
        viewer.require_rerun()
    out_dir = check_output_dir(out_dir)  # nothing is created until there is something to write
    dev = resolve_device(device)
    choice = resolve_front_end(_front_end_spec(front_end, checkpoint), dev, overrides, config_path)
    request = _Request(out_dir, mode, use_gnss, initial_pose, dev, progress, config_path,
                       None if rerun_path is None else Path(rerun_path), odometry_bag)
    seq = _open_recording(sequence, out_dir, choice.cfg, calib_dir)
    try:
        return _run(seq, choice, request)
    finally:
        seq.close()  # a bag's open readers


@dataclass(frozen=True)
class _Request:
    """What :func:`run_sequence` was asked for, beside the recording and the front end."""

    out_dir: Path
    mode: str
    use_gnss: bool
    initial_pose: str | None
    device: Any
    progress: bool
    config_path: str | Path | None
    rerun_path: Path | None
    odometry_bag: str | Path | None


def _run(seq, choice, req: _Request) -> RunSummary:
    """Validate, replay, smooth, evaluate, write and plot one recording (:func:`run_sequence`)."""
    from hybrid.engine.replay import estimate_sequence

    cfg, model, out_dir = choice.cfg, choice.model, req.out_dir
    seq.validate()  # every table, the calibration and metadata, before the front end runs
    if req.use_gnss:
        _check_gnss_usable(seq)
    # Locked against a second run; a user's file where an output goes stops the run here.
    with RunOutputs(out_dir, RUN_OUTPUTS, inputs=(req.config_path, choice.checkpoint),
                    command="run-sequence") as outputs:
        capture_on = req.rerun_path is not None and model is not None  # the network's matches
        with viewer.RadarMatchCapture(model) if capture_on else contextlib.nullcontext() as capture:
            est = estimate_sequence(seq, model, cfg, req.mode, req.use_gnss, req.initial_pose,
                                    req.device, req.progress, front_end=choice.make(seq.calib))
        rel = est.replay.rel
        n_cam_missing = int((rel.flags[:, 0] < 0.5).sum())
        if n_cam_missing and model is not None and cfg.model.use_camera:  # else no camera is read
            log.warning("%s: %d of %d frames without a valid camera pair: the network ran with the "
                        "camera flagged missing", seq.name, n_cam_missing, len(rel.frames))
        gt = None
        if seq.has_poses("radar"):
            gt = ground_truth_trajectory(seq, est.replay.state_t_us, "radar")
            est = anchor_to_ground_truth(est, gt.T_world_sensor[0] @ inverse(seq.calib.T_applanix_radar))
        metrics = _run_metrics(seq, est, gt, choice, req.mode)
        for folder in (out_dir, out_dir / "trajectories", out_dir / "plots"):  # a killed run's temps
            remove_stale_temps(folder)
        files = _write_results(outputs.stage, seq, est, cfg, gt, metrics)
        shown = _shown_trajectories(est, gt)
        files += _plot_run(outputs.stage / "plots", seq, est, gt, metrics, shown)
        files = [outputs.final(f) for f in files]
        outputs.commit()
    if req.rerun_path is not None:
        files.append(viewer.write_recording(req.rerun_path, *viewer.records_from_run(
            seq, rel.frames, cfg.data, shown, capture, est.runs["smoothed"].result), title=seq.name))
    if req.odometry_bag is not None:
        from hybrid.ros.bag import write_run_odometry

        n = write_run_odometry(out_dir, seq.calib, req.odometry_bag, cfg.ros)
        log.info("%d smoothed poses written to %s", n, req.odometry_bag)
    body, length = ((format_comparison(metrics), gt.path_length_m()) if gt is not None
                    else (NO_GT, est.open_loop.path_length_m()))
    table = (f"{seq.name} ({seq.weather}), {len(rel.frames)} frames, {length:.0f} m, mode {req.mode}\n\n"
             + body + f"\n\nwritten to {out_dir}")
    return RunSummary(metrics=metrics, table=table, out_dir=out_dir, files=files)


def _run_metrics(seq, est, gt, choice, mode: str) -> dict[str, Any]:
    """The run's own record in metrics.json (each trajectory's result is added beside it)."""
    rp = est.replay
    n_frames = len(rp.rel.frames)
    return {
        "sequence": seq.name, "weather": seq.weather, "front_end": choice.name,
        "checkpoint": str(choice.checkpoint) if choice.checkpoint is not None else None,
        "mode": mode, "frames": n_frames,
        "path_length_m": gt.path_length_m() if gt is not None else est.open_loop.path_length_m(),
        "network_ms_per_frame": 1e3 * rp.network_seconds / n_frames,
        "ground_truth": gt is not None,
    }


def _front_end_spec(front_end: str | Path | None, checkpoint: str | Path | None) -> str | Path:
    """What ``--front-end`` / ``--checkpoint`` (its older name) ask for; the shipped checkpoint
    without either."""
    if front_end is not None and checkpoint is not None and str(front_end) != str(checkpoint):
        raise ConfigError(f"--front-end {front_end} and --checkpoint {checkpoint}: give one "
                          "(--checkpoint is the older name of --front-end)")
    spec = front_end if front_end is not None else checkpoint
    if spec is None:
        spec = DEFAULT_CHECKPOINT
        if not spec.is_file():
            raise CheckpointError(f"the shipped checkpoint {spec} is missing; pass "
                                  "--front-end (train one with 'hybrid train')")
    return spec


def _open_recording(sequence: str | Path | None, out_dir: Path, cfg, calib_dir):
    """The recording: the given sequence folder, the default drive (simulated once), or a ROS
    bag read in place (:class:`hybrid.ros.bag.BagRecording`, the topics of ``cfg.ros``;
    ``calib_dir``: the calibration of a bag that carries none)."""
    if sequence is None:
        return BoreasSequence(default_sequence(out_dir), cfg.data)
    from hybrid.ros.bag import BagRecording, is_bag

    if not is_bag(sequence):
        if calib_dir is not None:
            log.warning("--calib applies to bag input only; %s is read with its own calib/", sequence)
        return BoreasSequence(sequence, cfg.data)
    return BagRecording(sequence, cfg.ros, cfg.data, calib_dir=calib_dir)


def _stats(name: str, est, cfg, gt, n_frames: int, T_b_r: np.ndarray) -> dict[str, Any]:
    """The statistics beside trajectory ``name``'s errors: the open loop's per-frame
    consistency, a smoothed run's NEES, graph time and GNSS fixes."""
    stats: dict[str, Any] = {}
    rel = est.replay.rel
    if name == "open_loop":
        if gt is not None:
            stats.update(relative_pose_consistency(rel, cfg.graph))
        return stats
    run = est.runs[name]
    if gt is not None:
        stats["nees"] = pose_consistency(run.result, gt.T_world_sensor @ inverse(T_b_r))["nees"]
    stats["graph_ms_per_frame"] = 1e3 * run.graph_seconds / n_frames
    if run.gnss_fixes:  # fixes the innovation gate kept out (graphs/gnss_gate.py)
        stats["gnss_fixes"], stats["gnss_rejected"] = len(run.gnss_fixes), run.result.gnss_rejected
    return stats


def _write_results(out_dir: Path, seq: BoreasSequence, est, cfg, gt, metrics: dict[str, Any]
                   ) -> list[Path]:
    """One result record per trajectory into ``metrics`` (both Boreas protocols, ATE,
    consistency), and the files under ``out_dir`` (the run's staging folder): each trajectory
    with its ground truth beside it (the numbers are computed on those), the marginal
    covariances, metrics.json, config.yaml."""
    from hybrid.configio import to_yaml

    T_b_r = seq.calib.T_applanix_radar
    estimates = {"open_loop": est.open_loop, **{name: run.trajectory for name, run in est.runs.items()}}
    traj_dir = out_dir / "trajectories"
    files: list[Path] = []
    for name, traj in estimates.items():
        stats = _stats(name, est, cfg, gt, metrics["frames"], T_b_r)
        result = evaluate_trajectory(name, traj, seq.root, T_b_r, ground_truth=gt, stats=stats)
        metrics[name] = result.to_dict()
        if not result.protocols and result.ate is None:
            metrics[name]["error"] = NO_GT
        files += result.write_trajectories(traj_dir)
    for name, run in est.runs.items():
        files.append(write_cov_csv(traj_dir / f"{name}_cov.csv", run.result.t_us,
                                    run.result.cov_rot_trans))
    files.append(write_output_text(out_dir / "metrics.json", json.dumps(metrics, indent=2)))
    files.append(write_output_text(out_dir / "config.yaml", to_yaml(cfg)))
    return files


def _shown_trajectories(est, gt) -> dict[str, Any]:
    """The trajectories the plots and the recording show, by label."""
    shown = {"open loop": est.open_loop, "smoothed": est.runs["smoothed"].trajectory}
    if gt is not None:
        shown = {"ground truth": gt, **shown}
    if "smoothed_gnss" in est.runs:
        shown["smoothed + GNSS"] = est.runs["smoothed_gnss"].trajectory
    return shown


def _plot_run(plot_dir: Path, seq: BoreasSequence, est, gt, metrics: dict[str, Any],
              shown: dict[str, Any]) -> list[Path]:
    """Top-down trajectories, errors per segment length, attention masks, covariance ellipses."""
    files: list[Path] = []
    gnss_xy = None
    if "smoothed_gnss" in est.runs:
        gnss_xy = np.array([f.pos_enu[:2] for f in est.runs["smoothed_gnss"].gnss_fixes]).reshape(-1, 2)
    files.append(plots.plot_trajectories(plot_dir / "trajectories.png", shown, gnss_xy,
                                         f"{seq.name} ({seq.weather})"))
    if gt is not None:
        files.append(plots.plot_segment_errors(
            plot_dir / "segment_errors.png",
            {k: metrics[k] for k in ("open_loop", "smoothed", "smoothed_gnss") if k in metrics}))
    rel = est.replay.rel
    if rel.frames:  # every front end gets the figure (the same files for every run)
        t0_us = np.array([f.t0_us for f in rel.frames])
        files.append(plots.plot_masks(plot_dir / "attention_masks.png", rel.masks,
                                      (t0_us - t0_us[0]) / US_PER_S, rel.flags,
                                      no_masks=f"front end {metrics['front_end']}"))
    if gt is not None:
        base = est.runs["smoothed"]
        res = base.result
        files.append(plots.plot_covariance_ellipses(plot_dir / "covariance_ellipses.png", gt,
                                                    base.trajectory, res.cov_rot_trans,
                                                    res.T_w_b[:, :3, :3]))
    return files
