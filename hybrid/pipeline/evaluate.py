"""``hybrid evaluate``: the paper's tables over many sequences, models and trajectories.

Models are checkpoints (RaCI-Net variants: two-stage, soft fusion, ablations) or classical
front ends (``hybrid.front_ends``), each run through the engine as ``run-sequence`` runs it,
then the same open-loop / smoothed / smoothed+GNSS path: ``baseline:radar-icp`` (strongest
returns + point-to-point ICP, no learning, with fixed covariances), ``baseline:kiss-icp``
(KISS-ICP on the strongest returns with per-azimuth deskew, fixed covariances; needs the
``kiss`` extra), ``baseline:correlation`` (the gyro's rotation and the scans' correlation
shift, no network); and two references:
``baseline:mean-motion`` (the training split's mean relative pose for every frame, with the
training spread as its covariance: what a network that learned nothing from its sensors would
output; needs ``DATA/train``) and ``baseline:imu`` (IMU-only dead reckoning from the true initial
state; open loop only).

Aggregation follows the paper / pyboreas: the KITTI errors are averaged over the segments of a
sequence, then over sequences (per segment length, per weather, and overall).

Writes ``OUT/results.md``, ``OUT/per_sequence.csv``, ``OUT/per_length.csv``,
``OUT/per_weather.csv`` and ``OUT/results.json`` (atomically), and every model's trajectories
with their ground truth, ``OUT/trajectories/<model>/<sequence>/``
(:meth:`hybrid.metrics.OdometryResult.write_trajectories`).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from hybrid.configio import to_yaml
from hybrid.data.sequence import BoreasSequence, find_sequences
from hybrid.engine.inference import resolve_device
from hybrid.errors import DataError
from hybrid.outdir import RunOutputs, check_output_dir, safe_name, write_output_text
from hybrid.pipeline.evaluate_sequence import evaluate_sequence
from hybrid.pipeline.evaluate_tables import aggregate, format_results
from hybrid.pipeline.evaluated_model import EvaluatedModel, shared_graph


EVALUATE_OUTPUTS = ("results.json", "results.md", "per_sequence.csv", "per_length.csv",
                    "per_weather.csv", "summary.csv", "config.yaml", "plots/*/*_trajectories.png",
                    "plots/*/*_masks.png", "trajectories/*.txt", "trajectories/*.tum")


def _evaluate_models(models: list, seqs: list[Path], out_dir: Path, graph, source: str,
                     use_gnss: bool, mode: str, plots: bool, cache_dir, open_loop_only: bool,
                     initial_pose: str | None) -> str:
    """Every model on every sequence; tables, plots and trajectories written under ``out_dir``."""
    from tqdm import tqdm

    results: dict[str, dict[str, Any]] = {}
    for model in models:
        spec = model.spec
        plot_dir = out_dir / "plots" / model.name if plots else None
        traj_root = out_dir / "trajectories" / model.name
        per_seq = [evaluate_sequence(model, p, use_gnss, mode, plot_dir, cache_dir, open_loop_only,
                                     initial_pose, traj_root / safe_name(p.resolve().name, "sequence"))
                   for p in tqdm(seqs, desc=f"evaluate {model.name}", unit="seq", disable=None)]
        name = model.name
        while name in results:
            name += "'"
        results[name] = {"spec": str(spec), "sequences": per_seq, "aggregate": aggregate(per_seq)}
    write_output_text(out_dir / "config.yaml",
                      f"# graph settings shared by every model, from {source}\n"
                      + to_yaml(dataclasses.replace(models[0].cfg, graph=graph)))
    md, csvs = format_results(results)
    write_output_text(out_dir / "results.json", json.dumps(results, indent=2))
    for fname, text in csvs.items():
        write_output_text(out_dir / fname, text)
    write_output_text(out_dir / "results.md", md + "\n")
    return md


def evaluate(checkpoints: list[str | Path], data_dir: str | Path, out_dir: str | Path,
             split: str = "test", use_gnss: bool = True, overrides: tuple[str, ...] = (),
             config_path: str | Path | None = None, device: str | None = None,
             mode: str = "batch", plots: bool = True, cache_dir: str | Path | None = None,
             open_loop_only: bool = False, initial_pose: str | None = None) -> str:
    """Evaluate every model on every sequence of ``data_dir/split`` (or ``data_dir``); with
    ``plots``, per-sequence trajectory and attention-mask plots go to ``OUT/plots/<model>/``.

    With ``cache_dir``, each model's relative poses per sequence are kept in
    ``cache_dir/<model>/<sequence>.npz`` and reused while the network weights, the data/model
    settings and the frames are the same: a rerun with other graph settings (``--set graph.…``)
    then costs only the factor graph. With ``open_loop_only`` no factor graph runs (the
    open-loop rows only: a quick screen of networks).

    Every model runs with the same graph settings (:func:`shared_graph`); the effective
    config goes to ``OUT/config.yaml``. ``initial_pose`` as in ``run-sequence``."""
    data_dir = Path(data_dir)
    root = data_dir / split if (data_dir / split).is_dir() else data_dir
    seqs = find_sequences(root)
    if not seqs:
        raise DataError(f"{root}: no sequences to evaluate")
    dev = resolve_device(device)
    out_root = check_output_dir(out_dir)

    # Every checkpoint loads and every sequence's tables are checked before any network runs.
    models = [EvaluatedModel(str(spec), overrides, config_path, dev, train_dir=data_dir / "train")
              for spec in checkpoints]
    for model in models:
        for p in seqs:
            BoreasSequence(p, model.cfg.data).validate()
    graph, source = shared_graph(models)
    # Staged, then moved into OUT (locked; a user's file in the way stops the run here).
    with RunOutputs(out_root, EVALUATE_OUTPUTS, inputs=(config_path, *checkpoints),
                    command="evaluate") as outputs:
        md = _evaluate_models(models, seqs, outputs.stage, graph, source, use_gnss, mode, plots,
                              cache_dir, open_loop_only, initial_pose)
        outputs.commit()
    return md
