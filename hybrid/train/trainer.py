"""``hybrid train``: RaCI-Net training with weighted MSE, then Gaussian NLL; KITTI validation.

Data layout: ``DATA/train/<sequence>/`` (required) and ``DATA/val/<sequence>/`` (optional), each
a Boreas-layout sequence (as written by ``hybrid simulate --recipe``).

Determinism: the model is initialised from ``train.seed``; the order of training windows in
epoch ``e`` is a permutation drawn from a generator seeded with ``(seed, e)``, so a run resumed
at an epoch boundary visits the same windows in the same order as an uninterrupted one.

Distributed: under ``torchrun --nproc_per_node N hybrid train ...`` each rank takes every N-th
window of the epoch's permutation (gloo on CPU, NCCL on CUDA); rank 0 validates and writes.
"""
from __future__ import annotations

import json
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Subset

from hybrid.config import Config, config_to_dict
from hybrid.configio import to_yaml
from hybrid.data.dataset import FrameWindowDataset, collate, pose_body_rotation
from hybrid.data.fileio import write_text_atomic
from hybrid.data.sequence import find_sequences
from hybrid.errors import CheckpointError, ConfigError, DataError, OutputError

from hybrid.engine.inference import predict_sequence
from hybrid.outdir import acquire_lock, check_output_dir, clear_outputs, remove_stale_temps
from hybrid.checkpoint import load_checkpoint, load_model_state, save_checkpoint
from hybrid.train.config import split_init_entry
from hybrid.train.distributed import DistContext, pick_device
from hybrid.train.validation import sequence_entry, summarise
from hybrid.train.heads_stage import (encode_sequence, encode_windows, encoding_key, load_encodings, lr_factor,
                                      save_encodings, train_heads)
from network.losses import format_loss_weights, loss_weights, raci_loss, radar_descriptor_loss
from network.prior import frame_dt_from_stamps
from network.raci_net import RaciNet

log = logging.getLogger(__name__)

LAST = "last.pt"
BEST = "best.pt"
HISTORY = "history.json"


@dataclass
class TrainResult:
    """Where the run wrote its checkpoints, and the per-epoch history."""

    out_dir: Path
    last: Path
    best: Path | None
    history: list[dict[str, Any]] = field(default_factory=list)
    loss_weights: np.ndarray | None = None


def _write_json_atomic(path: Path, obj: Any) -> None:
    write_text_atomic(path, json.dumps(obj, indent=2))


def _split_dirs(data_dir: Path) -> tuple[list[Path], list[Path]]:
    data_dir = Path(data_dir)
    train_dir, val_dir = data_dir / "train", data_dir / "val"
    if not train_dir.is_dir():
        raise DataError(f"{data_dir}: expected a train/ folder of sequences (and optionally val/), "
                        "as written by 'hybrid simulate --recipe'")
    train = find_sequences(train_dir)
    if not train:
        raise DataError(f"{train_dir}: no sequences found")
    val = find_sequences(val_dir) if val_dir.is_dir() else []
    return train, val


def training_statistics(ds: FrameWindowDataset) -> tuple[np.ndarray, np.ndarray]:
    """All training targets ``(N, 6)`` and resampled IMU samples ``(N * S, 6)`` of ``ds``."""
    frames = [f for seq_frames in ds.frames for f in seq_frames]
    if not frames:
        raise DataError("training data has no estimation frames")
    targets = np.stack([f.target for f in frames])
    imu = np.concatenate([f.imu_resampled for f in frames])
    return targets, imu


def set_output_normalisation(model: RaciNet, targets: np.ndarray, min_std: float = 1e-4) -> None:
    """Scale the pose head (and the covariance head's starting point) to the training targets.

    ``min_std`` floors each component's spread (m / rad) so that a training split without motion
    in some component (a tiny or straight-line set) does not make the head insensitive there.
    """
    t = torch.from_numpy(np.asarray(targets, dtype=np.float64))
    mean = t.mean(0).float()
    std = t.std(0, correction=0).clamp_min(min_std).float()
    model.pose_head.set_normalisation(mean, std)
    model.covariance_head.set_target_std(std)


def init_modules_from(model: RaciNet, path: Path, modules: tuple[str, ...]) -> list[str]:
    """Copy the weights (and buffers) of ``modules`` from the checkpoint at ``path`` into ``model``.

    A module that the model or the checkpoint does not have is skipped; a module present in both
    with different shapes (another model config) is an error, as is a checkpoint with none of
    the modules. Returns the names of the modules copied.
    """
    ckpt = load_checkpoint(path, map_location="cpu")
    own = model.state_dict()
    copied: list[str] = []
    updates: dict[str, torch.Tensor] = {}
    for module in modules:
        keys = [k for k in own if k.startswith(module + ".")]
        theirs = [k for k in ckpt.model_state if k.startswith(module + ".")]
        if not keys or not theirs:
            continue
        for k in keys:
            if k not in ckpt.model_state or tuple(ckpt.model_state[k].shape) != tuple(own[k].shape):
                got = tuple(ckpt.model_state[k].shape) if k in ckpt.model_state else "missing"
                raise CheckpointError(f"train.init_from {path}: {k} is {got} in the checkpoint, "
                                      f"{tuple(own[k].shape)} in this model (another {module} config)")
            updates[k] = ckpt.model_state[k]
        copied.append(module)
    if not copied:
        raise CheckpointError(f"train.init_from {path}: the checkpoint has none of {list(modules)} "
                              "of this model")
    model.load_state_dict({**own, **updates}, strict=True)
    return copied


def _radar_aux_target(cfg: Config, target: torch.Tensor) -> torch.Tensor | None:
    """``[t_x, t_y, yaw]`` of the radar-frame target (the SVD pose lives in the radar plane)."""
    if cfg.data.pose_frame.value != "radar":
        return None
    return target[..., [0, 1, 5]]


def validate(model: RaciNet, cfg: Config, sequences: list[Path], device: torch.device
             ) -> dict[str, Any]:
    """KITTI drift of the open-loop trajectory on each validation sequence, under the Boreas
    protocol ``hybrid.metrics.HEADLINE`` (``run-sequence``'s and ``hybrid metrics``' definition),
    and the mean per-frame translation / rotation RMSE (defined even for sequences shorter than
    100 m)."""
    per_seq = []
    for path in sequences:
        pred = predict_sequence(model, path, cfg.data, device, chunk=cfg.train.val_chunk)
        per_seq.append(sequence_entry(path, pred.frames, pred.pose, cfg))
    return summarise(per_seq)


def _score(val: dict[str, Any], train_loss: float) -> float:
    """Model selection: validation KITTI t_err if defined, else frame RMSE, else train loss."""
    for key in ("t_err_pct", "frame_t_rmse_m"):
        if key in val and math.isfinite(val[key]):
            return float(val[key])
    return train_loss


def prepare_run_folder(out_dir: Path, resume: bool, overwrite: bool, is_main: bool = True) -> None:
    """Check the run folder before any data is read.

    A non-empty folder is an earlier run: continued with ``resume``, restarted with
    ``overwrite`` (its ``last.pt``, ``best.pt`` and ``history.json`` deleted once config,
    checkpoints and data have been checked: :meth:`_RunFolder.start_writing`), else refused, so
    a typo in ``--out`` cannot overwrite a week of training. Stale temp files of a killed
    checkpoint write (``.last.pt.*.tmp``) are removed (main process only).

    Raises:
        ConfigError: ``resume`` and ``overwrite`` together.
        OutputError: the folder is a file or not writable, or holds files and neither flag is set.
    """
    if resume and overwrite:
        raise ConfigError("train: --resume continues a run and --overwrite restarts it; give one")
    check_output_dir(out_dir)
    if is_main:
        remove_stale_temps(out_dir, ".*.tmp")
    if resume or not out_dir.is_dir():
        return
    found = sorted(p.name for p in out_dir.iterdir())
    if found and not overwrite:
        shown = ", ".join(found[:4]) + (", ..." if len(found) > 4 else "")
        raise OutputError(f"train: run folder {out_dir} is not empty ({shown}); pass --resume to "
                          "continue that run or --overwrite to start it again")


def train(cfg: Config, data_dir: str | Path, out_dir: str | Path, resume: bool = False,
          overwrite: bool = False) -> TrainResult:
    """Train RaCI-Net; writes ``OUT/last.pt``, ``OUT/best.pt``, ``OUT/history.json``.

    ``OUT`` must be empty or new unless ``resume`` (continue from ``OUT/last.pt``) or
    ``overwrite`` (start again there); see :func:`prepare_run_folder`.
    """
    tc = cfg.train
    out_dir = Path(out_dir)
    prepare_run_folder(out_dir, resume, overwrite, DistContext.from_env().is_main)
    ctx = DistContext.from_env()
    device = pick_device(tc.device, ctx)
    ctx.init(device)
    if tc.threads > 0:
        torch.set_num_threads(tc.threads)
    out_dir = Path(out_dir)
    run = _RunFolder(out_dir, cfg, overwrite, ctx.is_main)
    try:
        return _train(cfg, Path(data_dir), run, resume, ctx, device)
    finally:
        run.release()
        ctx.shutdown()


class _RunFolder:
    """The run folder, untouched until :meth:`start_writing`: every check (config, data,
    ``--resume`` / ``init_from`` checkpoints, the heads cache) comes first, so a refused run
    rewrites nothing. Then it is locked against a second writer, an ``--overwrite``'s earlier
    checkpoints go, and the effective config is written."""

    def __init__(self, out_dir: Path, cfg: Config, overwrite: bool, is_main: bool) -> None:
        self.out_dir, self.cfg, self.overwrite, self.is_main = out_dir, cfg, overwrite, is_main
        self._lock: int | None = None

    def start_writing(self) -> None:
        if not self.is_main or self._lock is not None:
            return
        self._lock = acquire_lock(self.out_dir)
        if self.overwrite:
            clear_outputs(self.out_dir, (LAST, BEST, HISTORY))
        write_text_atomic(self.out_dir / "config.yaml", to_yaml(self.cfg))  # the effective config

    def release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None


def _train(cfg: Config, data_dir: Path, run: _RunFolder, resume: bool, ctx: DistContext,
           device: torch.device) -> TrainResult:
    tc = cfg.train
    out_dir = run.out_dir
    train_paths, val_paths = _split_dirs(data_dir)
    if tc.val_max_sequences:
        val_paths = val_paths[: tc.val_max_sequences]
    ds = FrameWindowDataset(train_paths, cfg.data)
    if len(ds) == 0:
        raise DataError(f"{data_dir / 'train'}: no training windows of {cfg.data.window} frames")
    targets, imu_samples = training_statistics(ds)
    weights = loss_weights(torch.from_numpy(targets), tc.loss_lambda).float()
    if ctx.is_main:
        log.info("loss weights (w_i = 1/(|mean_i| + %.2f std_i)):\n%s", tc.loss_lambda,
                 format_loss_weights(weights))

    torch.manual_seed(tc.seed)
    torch.use_deterministic_algorithms(True, warn_only=True)
    model = RaciNet(cfg.model)
    if cfg.model.use_imu:
        model.imu_encoder.fit_normalisation(torch.from_numpy(imu_samples).float())
    set_output_normalisation(model, targets)
    if cfg.model.pose_prior.value != "none":
        if cfg.model.pose_prior.value == "imu_radar" and cfg.data.pose_frame.value != "radar":
            raise ConfigError("model.pose_prior=imu_radar: the radar fit's translation is in the radar "
                              "frame; it needs data.pose_frame=radar")
        model.set_pose_frame_rotation(torch.from_numpy(pose_body_rotation(ds.sequences[0], cfg.data)))
    if tc.init_from and not resume:
        source: dict[str, str] = {}
        for entry in tc.init_from:
            init_path, listed = split_init_entry(entry)
            modules = tc.init_modules if listed is None else listed
            copied = init_modules_from(model, Path(init_path), modules)
            if listed is not None and len(copied) < len(listed):
                # an explicit PATH:module list is a promise, not a filter
                missing = [m for m in modules if m not in copied]
                raise CheckpointError(f"train.init_from {init_path}: {missing} not in both the checkpoint "
                                      "and this model")
            for module in copied:
                if module in source:
                    raise CheckpointError(f"train.init_from: {module} is in both {source[module]} "
                                          f"and {init_path}; list it in one checkpoint only "
                                          "(narrow it with PATH:module+module or train.init_modules)")
                source[module] = init_path
        if ctx.is_main:
            log.info("initialised %s", ", ".join(f"{m} from {p}" for m, p in source.items()))
    model.to(device)
    if tc.stage == "heads":
        return _train_heads_stage(model, cfg, ds, val_paths, run, weights, ctx)
    optimizer = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    start_epoch, history, best_score = 0, [], math.inf
    last_path, best_path = out_dir / LAST, out_dir / BEST

    if resume:
        if not last_path.is_file():
            raise CheckpointError(f"--resume: {last_path} does not exist")
        ckpt = load_checkpoint(last_path, map_location="cpu")
        if config_to_dict(ckpt.config)["model"] != config_to_dict(cfg)["model"]:
            raise CheckpointError(f"--resume: {last_path} was trained with another model config")
        load_model_state(model, ckpt, last_path)
        model.to(device)
        if ckpt.optimizer_state is not None:
            optimizer.load_state_dict(ckpt.optimizer_state)
        start_epoch = ckpt.epoch
        history = list((ckpt.metrics or {}).get("history", []))
        best_score = float((ckpt.metrics or {}).get("best_score", math.inf))
        if ckpt.rng_state and "torch" in ckpt.rng_state:
            torch.set_rng_state(ckpt.rng_state["torch"])
        if ctx.is_main:
            log.info("resumed from %s after epoch %d", last_path, start_epoch)
    run.start_writing()

    # The covariance head gets no gradient during the MSE warm-up (and the score decoder none
    # without the auxiliary loss): DDP must be told some parameters may be unused.
    net = DistributedDataParallel(model, find_unused_parameters=True) if ctx.enabled else model
    radar_aux = cfg.model.use_radar and cfg.data.pose_frame.value == "radar"
    aux_weight = tc.aux_radar_weight if radar_aux else 0.0
    match_weight = tc.aux_radar_match_weight if radar_aux else 0.0
    if tc.aux_radar_match_weight > 0 and not radar_aux and ctx.is_main:
        log.warning("train.aux_radar_match_weight is ignored: it needs model.use_radar and "
                    "data.pose_frame=radar")
    photo_weight = tc.aux_camera_photometric_weight if cfg.model.use_camera else 0.0
    if tc.aux_camera_photometric_weight > 0 and not cfg.model.use_camera and ctx.is_main:
        log.warning("train.aux_camera_photometric_weight is ignored: it needs model.use_camera")
    half_extent_m = 0.5 * cfg.model.radar_px * cfg.model.radar_res_m
    inlier_weight = tc.aux_radar_inlier_weight if radar_aux else 0.0
    desc_weight = tc.aux_radar_descriptor_weight if radar_aux else 0.0
    w_dev = weights.to(device)
    global_step = start_epoch * math.ceil(
        (min(len(ds), tc.max_windows_per_epoch or len(ds)) // ctx.world_size) / tc.batch_size)

    for epoch in range(start_epoch, tc.epochs):
        use_nll = epoch >= tc.nll_warmup_epochs
        gen = torch.Generator().manual_seed(tc.seed * 100_003 + epoch)
        order = torch.randperm(len(ds), generator=gen)
        if tc.max_windows_per_epoch:
            order = order[: tc.max_windows_per_epoch]
        n_per_rank = len(order) // ctx.world_size  # equal shards keep DDP ranks in lock-step
        shard = order[ctx.rank: n_per_rank * ctx.world_size: ctx.world_size].tolist()
        loader = DataLoader(Subset(ds, shard), batch_size=tc.batch_size, shuffle=False,
                            num_workers=tc.num_workers, collate_fn=collate)
        net.train()
        t_start, sums, n_batches = time.perf_counter(), {}, 0
        bar = None
        if ctx.is_main:
            from tqdm import tqdm

            bar = tqdm(total=len(loader), desc=f"epoch {epoch + 1}/{tc.epochs}", unit="batch",
                       leave=False, disable=None)
        for step, batch in enumerate(loader):
            b = {k: (v.to(device) if isinstance(v, torch.Tensor) else v) for k, v in batch.items()}
            # bf16 autocast (a GPU path): the SVD, inlier fit and gyro integration cast to fp32
            with torch.autocast(device_type=device.type, dtype=torch.bfloat16, enabled=tc.autocast_bf16):
                out = net(b["radar"], b["camera"], b["imu"], camera_valid=b["camera_valid"],
                          radar_valid=b["radar_valid"], frame_dt_s=frame_dt_from_stamps(b["t_us"]),
                          R_pose_body=b["R_pose_body"])
                terms = raci_loss(out.pose.float(), b["target"], w_dev, use_nll, log_var=out.log_var.float(),
                                  cov=out.cov.float(), covariance=cfg.model.covariance,
                                  radar_pose_aux=out.radar_pose_aux,
                                  radar_target=_radar_aux_target(cfg, b["target"]),
                                  radar_aux_weight=aux_weight, nll_weight=tc.nll_weight,
                                  nll_detach_pose=tc.nll_detach_pose,
                                  radar_matches=(out.radar_keypoints_m, out.radar_pseudo_m),
                                  radar_half_extent_m=half_extent_m, radar_match_weight=match_weight,
                                  camera=b["camera"], camera_flow=out.camera_flow,
                                  camera_frame_valid=out.flags[..., 0] > 0.5,
                                  camera_photometric_weight=photo_weight,
                                  radar_inlier_logits=out.radar_inlier_logits,
                                  radar_inlier_weight=inlier_weight if out.radar_inlier_logits is not None else 0.0)
                if desc_weight > 0:
                    enc = out.radar
                    terms["radar_desc"] = radar_descriptor_loss(
                        enc.keypoints_m, enc.evidence.lse, *enc.match_descriptors, b["target"][..., [0, 1, 5]],
                        cfg.model.radar_px, cfg.model.radar_res_m, cfg.model.radar_match_temperature,
                        enc.evidence.in_range)
                    terms["total"] = terms["total"] + desc_weight * terms["radar_desc"]
            for group in optimizer.param_groups:  # linear warm-up
                group["lr"] = tc.lr * lr_factor(global_step, tc.lr_warmup_steps)
            global_step += 1
            optimizer.zero_grad(set_to_none=True)
            terms["total"].backward()
            if tc.grad_clip_norm > 0:
                torch.nn.utils.clip_grad_norm_(net.parameters(), tc.grad_clip_norm)
            optimizer.step()
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach())
            n_batches += 1
            if bar is not None:
                bar.update(1)
                if step % tc.log_every == 0:
                    bar.set_postfix(loss=f"{float(terms['total'].detach()):.4g}")
                    if bar.disable:  # no terminal (e.g. nohup): progress goes to the log
                        log.info("epoch %d step %d/%d loss %.4g (%.2f windows/s)", epoch + 1,
                                 step + 1, len(loader), float(terms["total"].detach()),
                                 (step + 1) * tc.batch_size / (time.perf_counter() - t_start))
        if bar is not None:
            bar.close()
        elapsed = time.perf_counter() - t_start
        means = {k: ctx.all_reduce_mean(v / max(n_batches, 1)) for k, v in sums.items()}
        record: dict[str, Any] = {
            "epoch": epoch + 1, "loss": means, "nll": use_nll, "seconds": elapsed,
            "samples_per_s": len(shard) * ctx.world_size / max(elapsed, 1e-9),
        }
        if ctx.is_main:
            if val_paths:
                record["val"] = validate(model, cfg, val_paths, device)
            score = _score(record.get("val", {}), means.get("total", math.inf))
            record["score"] = score
            history.append(record)
            rng = {"torch": torch.get_rng_state()}
            is_best = score < best_score
            best_score = min(best_score, score)
            metrics = {"history": history, "best_score": best_score}
            save_checkpoint(last_path, config=cfg, model_state=model.state_dict(),
                            epoch=epoch + 1, loss_weights=weights,
                            optimizer_state=optimizer.state_dict(), rng_state=rng,
                            metrics=metrics)
            if is_best:
                save_checkpoint(best_path, config=cfg, model_state=model.state_dict(),
                                epoch=epoch + 1, loss_weights=weights, metrics=metrics)
            _write_json_atomic(out_dir / HISTORY, history)
            val = record.get("val", {})
            log.info("epoch %d/%d loss %.4g (%s) %.1f samples/s%s", epoch + 1, tc.epochs,
                        means.get("total", float("nan")), "nll" if use_nll else "mse",
                        record["samples_per_s"],
                        "".join(f" val {k} {val[k]:.4g}" for k in
                                ("t_err_pct", "r_err_deg_per_100m", "frame_t_rmse_m") if k in val))
        ctx.barrier()
    return TrainResult(out_dir=out_dir, last=last_path,
                       best=best_path if best_path.exists() else None, history=history,
                       loss_weights=weights.numpy())


def _train_heads_stage(model: RaciNet, cfg: Config, ds: FrameWindowDataset, val_paths: list[Path],
                       run: _RunFolder, weights: torch.Tensor, ctx: DistContext) -> TrainResult:
    """``train.stage=heads`` (``hybrid/train/heads_stage.py``): single process, CPU tensors."""
    if ctx.enabled:
        raise ConfigError("train.stage=heads runs in one process; start it without torchrun")
    model.cpu()
    t0 = time.perf_counter()
    cache_path = Path(cfg.train.heads_cache) if cfg.train.heads_cache else None
    key = encoding_key(model, cfg, [s.root for s in ds.sequences], val_paths)
    cached = load_encodings(cache_path, key, cfg) if cache_path is not None else None
    run.start_writing()
    out_dir = run.out_dir
    if cached is not None:
        train_enc, val_enc = cached
        log.info("heads stage: encodings from %s", cache_path)
    else:
        train_enc = encode_windows(model, ds)
        val_enc = [encode_sequence(model, p, cfg) for p in val_paths]
        if cache_path is not None:
            save_encodings(cache_path, key, train_enc, val_enc)
    log.info("encoded %d training windows and %d validation drives in %.0f s", len(train_enc), len(val_enc),
             time.perf_counter() - t0)
    last_path, best_path = out_dir / LAST, out_dir / BEST

    def save(epoch: int, metrics: dict[str, Any], is_best: bool) -> None:
        save_checkpoint(last_path, config=cfg, model_state=model.state_dict(), epoch=epoch,
                        loss_weights=weights, metrics=metrics)
        if is_best:
            save_checkpoint(best_path, config=cfg, model_state=model.state_dict(), epoch=epoch,
                            loss_weights=weights, metrics=metrics)
        _write_json_atomic(out_dir / HISTORY, metrics["history"])

    history = train_heads(model, cfg, train_enc, val_enc, weights, save)
    return TrainResult(out_dir=out_dir, last=last_path, best=best_path if best_path.exists() else None,
                       history=history, loss_weights=weights.numpy())
