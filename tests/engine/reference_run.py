"""The poses, covariances and metrics of run-sequence's and evaluate's paths on one tiny drive.

``make_reference.py`` stores them (``reference.npz``, ``reference.json``); ``test_reference.py``
recomputes them with the current code and holds them equal to 1e-9. The drive: a seeded 80 m
procedural drive with tiny sensors, a camera blackout and two dropped radar scans; the network:
an untrained seeded tiny RaCI-Net.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
REFERENCE_NPZ = HERE / "reference.npz"
REFERENCE_JSON = HERE / "reference.json"
FAULTS = ["camera_blackout:3.0:5.0:missing", "radar_drop:2"]
# Keys of metrics that are wall-clock times or paths of this run, not results.
VOLATILE = ("ms_per_frame", "checkpoint", "seconds")


def make_inputs(root: Path) -> tuple[Path, Path]:
    """The drive and the checkpoint under ``root``."""
    from hybrid.checkpoint import save_checkpoint
    from hybrid.sim.faults import parse_fault_specs
    from hybrid.sim.writer import simulate_sequence
    from network.raci_net import RaciNet
    from tiny import tiny_config, tiny_sim_config

    seq = simulate_sequence(root / "sim", "procedural:80", "sunny", 7, tiny_sim_config(),
                            faults=parse_fault_specs(FAULTS), name="reference")
    torch.manual_seed(0)
    cfg = tiny_config()
    ckpt = save_checkpoint(root / "tiny.pt", config=cfg, model_state=RaciNet(cfg.model).state_dict(),
                           epoch=0, loss_weights=torch.zeros(6))
    return seq, ckpt


def _result_arrays(prefix: str, res) -> dict[str, np.ndarray]:
    return {f"{prefix}/t_us": res.t_us, f"{prefix}/T_w_b": res.T_w_b,
            f"{prefix}/cov_rot_trans": res.cov_rot_trans, f"{prefix}/vel_w": res.vel_w,
            f"{prefix}/bias": res.bias}


def compute(root: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Arrays and metrics of run-sequence (batch and incremental, with GNSS) and of evaluate's
    network path (batch, with GNSS) on the reference drive, working under ``root``."""
    from hybrid.checkpoint import load_model
    from hybrid.data.sequence import BoreasSequence
    from hybrid.engine.replay import estimate_sequence
    from hybrid.engine.smoothing import GnssOptions
    from hybrid.evaluation import smooth
    from hybrid.pipeline.evaluate_sequence import evaluate_sequence
    from hybrid.pipeline.evaluated_model import EvaluatedModel
    from hybrid.pipeline.run_sequence import run_sequence

    torch.set_num_threads(1)
    seq_dir, ckpt = make_inputs(root)
    model, cfg, _ = load_model(ckpt)
    seq = BoreasSequence(seq_dir, cfg.data)
    arrays: dict[str, np.ndarray] = {}
    metrics: dict[str, Any] = {}
    for mode in ("batch", "incremental"):
        est = estimate_sequence(seq, model, cfg, mode=mode, use_gnss=True)
        arrays[f"run_{mode}/open_loop"] = est.open_loop.T_world_sensor
        arrays[f"run_{mode}/rel_pose"] = est.replay.rel.pose
        arrays[f"run_{mode}/rel_cov"] = est.replay.rel.cov
        for name, run in est.runs.items():
            arrays.update(_result_arrays(f"run_{mode}/{name}", run.result))
        summary = run_sequence(seq_dir, ckpt, root / f"out_{mode}", mode=mode, use_gnss=True,
                               progress=False)
        metrics[f"run_sequence_{mode}"] = summary.metrics
    ev_model = EvaluatedModel(str(ckpt), (), None, "cpu")
    rel = ev_model.relative_poses(seq)
    arrays["evaluate/rel_pose"], arrays["evaluate/rel_cov"] = rel.pose, rel.cov
    plain = smooth(seq, rel, cfg.data, cfg.graph, "batch")
    gnss = smooth(seq, rel, cfg.data, cfg.graph, "batch", gnss=GnssOptions(rate_hz=1.0, sigma_m=1.5))
    arrays["evaluate/open_loop"] = plain.open_loop.T_world_sensor
    arrays.update(_result_arrays("evaluate/smoothed", plain.smoothed_result))
    arrays.update(_result_arrays("evaluate/smoothed_gnss", gnss.smoothed_result))
    metrics["evaluate"] = evaluate_sequence(ev_model, seq_dir, use_gnss=True, mode="batch")
    return arrays, json.loads(json.dumps(metrics))


def strip_volatile(value: Any) -> Any:
    """``value`` without the timing and path entries (see ``VOLATILE``)."""
    if isinstance(value, dict):
        return {k: strip_volatile(v) for k, v in value.items()
                if not any(word in k for word in VOLATILE)}
    if isinstance(value, list):
        return [strip_volatile(v) for v in value]
    return value
