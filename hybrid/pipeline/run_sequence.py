"""``hybrid run-sequence``: network -> open-loop and smoothed trajectories -> metrics and plots.

Without a sequence argument it simulates the embedded default sequence (seeded, so always the
same) into ``OUT/default-sequence/`` and runs the shipped checkpoint on it.

Outputs in ``OUT/`` (each written atomically):
``metrics.json``; ``trajectories/{open_loop,smoothed,smoothed_gnss}.txt`` (Boreas odometry
format) and ``.tum``; ``trajectories/smoothed_cov.csv`` (t_us + row-major 6x6 marginal
covariance, GTSAM order ``[rot_x, rot_y, rot_z, t_x, t_y, t_z]``, body frame);
``plots/trajectories.png``, ``segment_errors.png``, ``attention_masks.png``,
``covariance_ellipses.png``.
"""
from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybrid.data.fileio import write_text_atomic
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import CheckpointError, DataError
from hybrid.geometry import inverse
from hybrid.outdir import check_output_dir, clear_outputs, remove_stale_temps
from hybrid.pipeline import plots
from hybrid.pipeline.inference import load_model, predict_sequence, resolve_device
from hybrid.pipeline.smoothing import (GnssOptions, pose_nees, relative_pose_consistency, smooth,
                                       trajectory_metrics)
from hybrid.pipeline.sources import RelativePoses
from hybrid.report import format_comparison
from hybrid.trajectory import Trajectory, write_boreas_odometry, write_tum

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
# Every file a run may write (relative to OUT); cleared before a run writes its own.
RUN_OUTPUTS = ("metrics.json",
               *(f"trajectories/{n}{e}" for n in ("open_loop", "smoothed", "smoothed_gnss")
                 for e in (".txt", ".tum")),
               "trajectories/smoothed_cov.csv", "trajectories/smoothed_gnss_cov.csv",
               *(f"plots/{p}.png" for p in ("trajectories", "segment_errors", "attention_masks",
                                            "covariance_ellipses")))


@dataclass
class RunSummary:
    """What ``run-sequence`` printed and wrote."""

    metrics: dict[str, Any]
    table: str
    out_dir: Path
    files: list[Path] = field(default_factory=list)


def _write_text_atomic(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, text)
    return path


def _write_traj(out: Path, name: str, traj: Trajectory) -> list[Path]:
    """Boreas odometry format and TUM, atomically (render to text, then replace)."""
    import io

    files = []
    for ext, writer in ((".txt", write_boreas_odometry), (".tum", write_tum)):
        buf = io.StringIO()
        writer(buf, traj)
        files.append(_write_text_atomic(out / f"{name}{ext}", buf.getvalue()))
    return files


def _write_cov_csv(path: Path, t_us: np.ndarray, cov: np.ndarray) -> Path:
    comps = ["rot_x", "rot_y", "rot_z", "t_x", "t_y", "t_z"]
    header = "t_us," + ",".join(f"c_{a}_{b}" for a in comps for b in comps)
    lines = [header] + [f"{int(t)}," + ",".join(f"{v:.9g}" for v in c.ravel())
                        for t, c in zip(t_us, cov)]
    return _write_text_atomic(path, "\n".join(lines) + "\n")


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
                 progress: bool = True) -> RunSummary:
    """Run the network and the smoother on one sequence; evaluate, write, plot."""
    out_dir = check_output_dir(out_dir)  # nothing is created until there is something to write
    if checkpoint is None:
        checkpoint = DEFAULT_CHECKPOINT
        if not checkpoint.is_file():
            raise CheckpointError(f"the shipped checkpoint {checkpoint} is missing; pass "
                                  "--checkpoint (train one with 'hybrid train')")
    dev = resolve_device(device)
    model, cfg, _ = load_model(checkpoint, dev, overrides, config_path)
    seq_path = Path(sequence) if sequence is not None else default_sequence(out_dir)
    seq = BoreasSequence(seq_path, cfg.data)
    seq.validate()  # every table, the calibration and metadata, before the network runs

    t0 = time.perf_counter()
    pred = predict_sequence(model, seq, cfg.data, dev, chunk=cfg.train.val_chunk,
                            progress=progress)
    net_seconds = time.perf_counter() - t0
    n_cam_missing = int((pred.flags[:, 0] < 0.5).sum())
    if n_cam_missing:
        log.warning("%s: %d of %d frames without a valid camera pair: the network ran with the "
                    "camera flagged missing", seq.name, n_cam_missing, len(pred.frames))
    rel = RelativePoses(frames=pred.frames, pose=pred.pose, cov=pred.cov, masks=pred.masks,
                        flags=pred.flags)

    runs = {"smoothed": smooth(seq, rel, cfg.data, cfg.graph, mode)}
    if use_gnss:
        runs["smoothed_gnss"] = smooth(seq, rel, cfg.data, cfg.graph, mode, gnss=GnssOptions())
    base = runs["smoothed"]
    gt = base.ground_truth
    T_b_r = seq.calib.T_applanix_radar

    metrics: dict[str, Any] = {
        "sequence": seq.name, "weather": seq.weather, "checkpoint": str(checkpoint),
        "mode": mode, "frames": len(pred.frames), "path_length_m": gt.path_length_m(),
        "network_ms_per_frame": 1e3 * net_seconds / len(pred.frames),
        "open_loop": {**trajectory_metrics(gt, base.open_loop),
                      **relative_pose_consistency(rel, cfg.graph)},
    }
    for name, run in runs.items():
        m = trajectory_metrics(gt, run.smoothed)
        m["nees"] = pose_nees(run.smoothed_result, gt.T_world_sensor @ inverse(T_b_r))
        m["graph_ms_per_frame"] = 1e3 * run.graph_seconds / len(pred.frames)
        if run.gnss_fixes:  # fixes the innovation gate kept out (graphs/gnss_gate.py)
            m["gnss_fixes"], m["gnss_rejected"] = len(run.gnss_fixes), run.smoothed_result.gnss_rejected
        metrics[name] = m

    traj_dir, plot_dir = out_dir / "trajectories", out_dir / "plots"
    clear_outputs(out_dir, RUN_OUTPUTS)  # an earlier run's files must not stand beside these
    for folder in (out_dir, traj_dir, plot_dir):  # temp files of a killed earlier run
        remove_stale_temps(folder)
    files = _write_traj(traj_dir, "open_loop", base.open_loop)
    for name, run in runs.items():
        files += _write_traj(traj_dir, name, run.smoothed)
        files.append(_write_cov_csv(traj_dir / f"{name}_cov.csv", run.smoothed_result.t_us,
                                    run.smoothed_result.cov_rot_trans))
    files.append(_write_text_atomic(out_dir / "metrics.json", json.dumps(metrics, indent=2)))

    shown = {"ground truth": gt, "open loop": base.open_loop, "smoothed": base.smoothed}
    gnss_xy = None
    if "smoothed_gnss" in runs:
        shown["smoothed + GNSS"] = runs["smoothed_gnss"].smoothed
        gnss_xy = np.array([f.pos_enu[:2] for f in runs["smoothed_gnss"].gnss_fixes]).reshape(-1, 2)
    files.append(plots.plot_trajectories(plot_dir / "trajectories.png", shown, gnss_xy,
                                         f"{seq.name} ({seq.weather})"))
    files.append(plots.plot_segment_errors(
        plot_dir / "segment_errors.png",
        {k: metrics[k] for k in ("open_loop", "smoothed", "smoothed_gnss") if k in metrics}))
    if pred.masks:
        t_s = (pred.t0_us - pred.t0_us[0]) * 1e-6
        files.append(plots.plot_masks(plot_dir / "attention_masks.png", pred.masks, t_s,
                                      pred.flags))
    res = base.smoothed_result
    files.append(plots.plot_covariance_ellipses(plot_dir / "covariance_ellipses.png", gt,
                                                base.smoothed, res.cov_rot_trans,
                                                res.T_w_b[:, :3, :3]))
    table = (f"{seq.name} ({seq.weather}), {len(pred.frames)} frames, "
             f"{gt.path_length_m():.0f} m, mode {mode}\n\n" + format_comparison(metrics)
             + f"\n\nwritten to {out_dir}")
    if not pred.frames:
        raise DataError(f"{seq.root}: no frames")
    return RunSummary(metrics=metrics, table=table, out_dir=out_dir, files=files)
