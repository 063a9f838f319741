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

import csv
import dataclasses
import hashlib
import importlib
import inspect
import io
import json
import logging
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from hybrid.checkpoint import effective_config
from hybrid.config import Config, config_to_dict
from hybrid.configio import to_yaml
from hybrid.consistency import (fit_correlated_errors, frame_error_autocorrelation, pose_consistency,
                                relative_pose_consistency)
from hybrid.constants import US_PER_S
from hybrid.data.sequence import BoreasSequence, find_sequences
from hybrid.engine.inference import resolve_device
from hybrid.engine.initial_pose import initial_pose as initial_pose_of
from hybrid.engine.replay import replay_sequence
from hybrid.engine.smoothing import GnssOptions, state_stamps
from hybrid.engine.sources import (RelativePoses, load_relative_poses, save_relative_poses,
                                   source_id)
from hybrid.errors import DataError
from hybrid.evaluation import ground_truth_trajectory, smooth, truth_and_open_loop
from hybrid.front_ends import REGISTRY, resolve_front_end
from hybrid.geometry import inverse
from hybrid.metrics import evaluate_trajectory
from hybrid.outdir import RunOutputs, check_output_dir, safe_name, write_output_text
from hybrid.report import NEES_NOTE, markdown_table

log = logging.getLogger(__name__)

TRAJECTORIES = ("open_loop", "smoothed", "smoothed_gnss")
BASELINE_PREFIX = "baseline:"
# front ends by name (hybrid.front_ends.REGISTRY), and two references that are no front end
BASELINES = (*REGISTRY, "mean-motion", "imu")
def mean_motion(train_dir: Path, cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Mean and population std ``(6,)`` of the relative poses (network order) of every frame of
    the sequences in ``train_dir``."""
    from hybrid.data.frames import build_frames

    paths = find_sequences(train_dir) if train_dir.is_dir() else []
    if not paths:
        raise DataError(f"baseline:mean-motion: {train_dir} holds no sequences (the training split "
                        "of --data is needed for the mean motion)")
    targets = np.concatenate([[f.target for f in build_frames(BoreasSequence(p, cfg.data), cfg.data)]
                              for p in paths])
    return targets.mean(0), targets.std(0)


def shared_graph(models: list["EvaluatedModel"]):
    """One graph config for every model of an evaluation: the first network's (its checkpoint's
    recommended settings < ``--config`` < ``--set``), else the baselines' (packaged defaults <
    ``--config`` < ``--set``). A model whose own settings differ is told so on the log (one line
    naming the fields) and runs with the shared ones. Returns ``(graph, source)``."""
    first = next((m for m in models if m.model is not None), models[0])
    graph = first.cfg.graph
    for m in models:
        if m.cfg.graph != graph:
            diff = [f.name for f in dataclasses.fields(graph)
                    if getattr(graph, f.name) != getattr(m.cfg.graph, f.name)]
            log.warning("%s: its graph settings differ from %s's in %s; every model runs with "
                        "%s's (override with --config/--set)", m.spec, first.spec,
                        ", ".join(diff), first.spec)
            m.cfg = dataclasses.replace(m.cfg, graph=graph)
    return graph, first.spec


class EvaluatedModel:
    """A model to evaluate: a front end (a checkpoint, or a classical one by name, e.g.
    ``baseline:radar-icp``: :func:`hybrid.front_ends.resolve_front_end`), run through the
    engine as run-sequence runs it, or one of the references ``baseline:mean-motion`` /
    ``baseline:imu``."""

    def __init__(self, spec: str, overrides: tuple[str, ...], config_path, device,
                 train_dir: Path | None = None) -> None:
        self.spec = spec
        self.choice = None
        if spec.startswith(BASELINE_PREFIX):
            kind = spec[len(BASELINE_PREFIX):]
            if kind not in BASELINES:
                raise DataError(f"unknown baseline {spec!r}; known: "
                                + ", ".join(BASELINE_PREFIX + b for b in BASELINES))
            self.name, self.model = kind, None
            if kind in REGISTRY:
                self.choice = resolve_front_end(kind, device, overrides, config_path)
                self.cfg = self.choice.cfg
            else:
                self.cfg = effective_config(None, config_path, overrides)
            if kind == "mean-motion":
                if train_dir is None:
                    raise DataError("baseline:mean-motion needs the training split (train_dir)")
                self.motion = mean_motion(train_dir, self.cfg)
        else:
            self.choice = resolve_front_end(Path(spec), device, overrides, config_path)
            self.model, self.cfg, self.name = self.choice.model, self.choice.cfg, self.choice.name
        self.device = device
        self._source: str | None = None

    @property
    def cacheable(self) -> bool:
        """Whether the relative poses are worth caching (the front ends; not the references)."""
        return self.choice is not None

    def source(self) -> str:
        """Cache key: the network's weights and the settings that shape its input/output."""
        if self._source is None:
            cfg = config_to_dict(self.cfg)
            settings = {"model": self.spec if self.model is None else None, "data": cfg["data"],
                        "network": cfg["model"], "engine": "replay"}
            if self.model is None and self.name in REGISTRY:
                # a classical front end's code (its fixed sigmas included) shapes its outputs
                module = importlib.import_module(REGISTRY[self.name])
                settings["front_end"] = hashlib.sha256(inspect.getsource(module).encode()).hexdigest()
            self._source = source_id(settings, None if self.model is None
                                     else self.model.state_dict())
        return self._source

    def cached_relative_poses(self, seq: BoreasSequence, cache_dir: Path | None) -> RelativePoses:
        """:meth:`relative_poses`, read from / written to ``cache_dir/<model>/<sequence>.npz``."""
        if cache_dir is None or not self.cacheable:
            return self.relative_poses(seq)
        from hybrid.data.frames import build_frames

        seq_name = safe_name(seq.root.resolve().name, "sequence")  # "." or ".." must not climb
        path = Path(cache_dir) / safe_name(self.name, "model") / f"{seq_name}.npz"
        rel, why = load_relative_poses(path, build_frames(seq, self.cfg.data), self.source())
        if rel is not None:
            log.info("%s: %s relative poses from %s", seq.name, self.name, path)
            return rel
        if path.exists():
            log.info("%s: recomputing %s (%s)", seq.name, path, why)
        rel = self.relative_poses(seq)
        save_relative_poses(path, rel, self.source())
        return rel

    def measured(self) -> dict[str, bool]:
        """What the relative poses measure (:class:`RelativePoses` ``rotation_measured``,
        ``planar``): the front end's own statement; the mean motion is a full 6-DoF guess."""
        if self.choice is not None:
            return dict(self.choice.measures)
        return {"rotation_measured": True, "planar": False}

    def relative_poses(self, seq: BoreasSequence) -> RelativePoses:
        if self.name == "mean-motion" and self.model is None:
            from hybrid.data.frames import build_frames

            frames = build_frames(seq, self.cfg.data)
            mean, std = self.motion
            cov = np.broadcast_to(np.diag(np.maximum(std, 1e-6) ** 2), (len(frames), 6, 6)).copy()
            return RelativePoses(frames=frames, pose=np.tile(mean, (len(frames), 1)), cov=cov, masks={})
        # The engine (as run-sequence replays a drive); its ISAM2 trajectory is what
        # smooth(mode="incremental") recomputes from these measurements.
        return replay_sequence(seq, self.model, self.cfg, np.eye(4), device=self.device,
                               front_end=self.choice.make(seq.calib)).rel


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
        from hybrid.pipeline import plots

        shown = {"ground truth": gt} if gt is not None else {}
        shown["open loop"] = open_loop
        if "smoothed" in runs:
            shown["smoothed"] = runs["smoothed"].smoothed
        if "smoothed_gnss" in runs:
            shown["smoothed + GNSS"] = runs["smoothed_gnss"].smoothed
        plots.plot_trajectories(plot_dir / f"{seq.name}_trajectories.png", shown,
                                title=f"{model.name}: {seq.name} ({seq.weather})")
        if rel.masks:
            t_s = (np.array([f.t0_us for f in rel.frames]) - rel.frames[0].t0_us) / US_PER_S
            plots.plot_masks(plot_dir / f"{seq.name}_masks.png", rel.masks, t_s, rel.flags)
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


def _mean(vals: list[float | None]) -> float | None:
    vals = [v for v in vals if v is not None and np.isfinite(v)]
    return float(np.mean(vals)) if vals else None


def aggregate(per_seq: list[dict[str, Any]]) -> dict[str, Any]:
    """Average over sequences: overall, per segment length and per weather, per trajectory."""
    agg: dict[str, Any] = {}
    for traj in TRAJECTORIES:
        rows = [r[traj] for r in per_seq if traj in r]
        if not rows:
            continue
        entry = {k: _mean([r.get(k) for r in rows])
                 for k in ("t_err_pct", "r_err_deg_per_100m", "ate_m", "nees", "cov_1sigma",
                           "cov_2sigma")}
        for key in ("kitti_2d", "kitti_3d"):  # both Boreas protocols, averaged over sequences
            entry[key] = {k: _mean([(r.get(key) or {}).get(k) for r in rows])
                          for k in ("t_err_pct", "r_err_deg_per_100m")}
        by_len: dict[int, list] = defaultdict(list)
        for r in rows:
            for pl in r.get("per_length", []):
                by_len[int(pl["length_m"])].append(pl)
        entry["per_length"] = [{"length_m": L,
                                "t_err_pct": _mean([p["t_err_pct"] for p in ps]),
                                "r_err_deg_per_100m": _mean([p["r_err_deg_per_100m"] for p in ps])}
                               for L, ps in sorted(by_len.items())]
        by_weather: dict[str, list] = defaultdict(list)
        for r in per_seq:
            if traj in r:
                by_weather[r["weather"]].append(r[traj])
        entry["per_weather"] = {w: {"t_err_pct": _mean([x.get("t_err_pct") for x in xs]),
                                    "r_err_deg_per_100m": _mean([x.get("r_err_deg_per_100m")
                                                                 for x in xs]),
                                    "ate_m": _mean([x.get("ate_m") for x in xs]),
                                    "sequences": len(xs)}
                                for w, xs in sorted(by_weather.items())}
        agg[traj] = entry
    acfs = [r["open_loop"]["error_acf"] for r in per_seq if r.get("open_loop", {}).get("error_acf")]
    if acfs and "open_loop" in agg:
        stacked = np.array(acfs, dtype=float)  # None (no pair at that lag) -> NaN
        count = np.sum(np.isfinite(stacked), axis=0)
        acf = np.where(count > 0, np.nansum(stacked, axis=0) / np.maximum(count, 1), np.nan)
        dt_s = float(np.median([r["open_loop"]["frame_dt_s"] for r in per_seq if "frame_dt_s" in r["open_loop"]]))
        c, tau = fit_correlated_errors(acf, dt_s)
        agg["open_loop"]["error_correlation"] = {
            "acf": [None if not np.isfinite(a) else float(a) for a in acf], "frame_dt_s": dt_s,
            "fit_correlation": c, "fit_time_constant_s": tau}
    return agg


ERROR_CORRELATION_NOTE = (
    "Autocorrelation of the normalised frame errors (mean over the 6 axes; 0 = independent, as "
    "plain between factors assume) and the white + Gauss-Markov fit c exp(-lag dt / tau): "
    "candidates for --set graph.learned_error_correlation=c --set "
    "graph.learned_error_time_constant_s=tau (pick on a validation split).")


def _lag(ec: dict, lag: int) -> float | None:
    acf = ec["acf"]
    return acf[lag - 1] if lag <= len(acf) else None


def _csv(rows: list[list[Any]], header: list[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def format_results(results: dict[str, dict[str, Any]]) -> tuple[str, dict[str, str]]:
    """Markdown report and CSV texts from ``{model: {"aggregate": .., "sequences": [..]}}``."""
    md = ["# Evaluation", ""]
    summary, per_len, per_w, per_s = [], [], [], []
    lengths = sorted({pl["length_m"] for r in results.values() for t in r["aggregate"].values()
                      for pl in t["per_length"]})
    for model, r in results.items():
        for traj, a in r["aggregate"].items():
            k3 = a.get("kitti_3d") or {}
            summary.append([model, traj, a["t_err_pct"], a["r_err_deg_per_100m"],
                            k3.get("t_err_pct"), k3.get("r_err_deg_per_100m"), a["ate_m"],
                            a["nees"], a["cov_1sigma"], a["cov_2sigma"]])
            by_len = {pl["length_m"]: pl for pl in a["per_length"]}
            per_len.append([model, traj] + [
                f"{by_len[L]['t_err_pct']:.2f}/{by_len[L]['r_err_deg_per_100m']:.2f}"
                if L in by_len and by_len[L]["t_err_pct"] is not None else None for L in lengths])
            for w, x in a["per_weather"].items():
                per_w.append([model, traj, w, x["t_err_pct"], x["r_err_deg_per_100m"], x["ate_m"],
                              x["sequences"]])
        for s in r["sequences"]:
            for traj in TRAJECTORIES:
                if traj in s:
                    per_s.append([model, s["sequence"], s["weather"], round(s["length_m"], 1),
                                  traj, s[traj].get("t_err_pct"),
                                  s[traj].get("r_err_deg_per_100m"), s[traj].get("ate_m"),
                                  s[traj].get("nees")])
    h_sum = ["model", "trajectory", "t_err 2d [%]", "r_err 2d [deg/100m]", "t_err 3d [%]",
             "r_err 3d [deg/100m]", "ATE [m]", "NEES (6 = ideal)", "1σ cover (0.68)",
             "2σ cover (0.95)"]
    md += ["## Overall (KITTI drift under the Boreas protocols 2d and 3d, averaged over 100–800 m "
           "segments, then sequences; the other tables: protocol 2d)", "",
           markdown_table(h_sum, summary), "", NEES_NOTE, ""]
    md += ["## Per segment length (t_err % / r_err °/100 m)", "",
           markdown_table(["model", "trajectory"] + [f"{L} m" for L in lengths], per_len), ""]
    h_w = ["model", "trajectory", "weather", "t_err [%]", "r_err [deg/100m]", "ATE [m]",
           "sequences"]
    md += ["## Per weather", "", markdown_table(h_w, per_w), ""]
    corr = [[model, *(_lag(ec, lag) for lag in (1, 4, 16)), ec["fit_correlation"], ec["fit_time_constant_s"]]
            for model, r in results.items()
            if (ec := r["aggregate"].get("open_loop", {}).get("error_correlation"))]
    if corr:
        md += ["## Frame-error correlation (open loop)", "",
               markdown_table(["model", "ACF 1 frame", "ACF 4 frames", "ACF 16 frames",
                               "fit c", "fit tau [s]"], corr), "", ERROR_CORRELATION_NOTE, ""]
    h_s = ["model", "sequence", "weather", "length [m]", "trajectory", "t_err [%]",
           "r_err [deg/100m]", "ATE [m]", "NEES"]
    csvs = {"per_sequence.csv": _csv(per_s, h_s), "per_length.csv": _csv(per_len, ["model", "trajectory"] + [str(L) for L in lengths]),
            "per_weather.csv": _csv(per_w, h_w), "summary.csv": _csv(summary, h_sum)}
    return "\n".join(md), csvs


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
