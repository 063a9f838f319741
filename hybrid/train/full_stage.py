"""The full training stage (``train.stage=full``): every block of RaCI-Net trained end to end on
windows of the training drives, with weighted MSE then Gaussian NLL (:func:`network.losses.raci_loss`)
plus the auxiliary terms, validated and checkpointed after each epoch.

Determinism: the order of training windows in epoch ``e`` is a permutation drawn from a
generator seeded with ``(seed, e)``, so a run resumed at an epoch boundary visits the same
windows in the same order as an uninterrupted one. Distributed: each rank takes every N-th
window of the epoch's permutation; rank 0 validates and writes.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Subset

from hybrid.checkpoint import load_checkpoint, load_model_state, save_checkpoint
from hybrid.config import Config, config_to_dict
from hybrid.data.dataset import FrameWindowDataset, collate
from hybrid.errors import CheckpointError
from hybrid.train.distributed import DistContext
from hybrid.train.heads_stage import lr_factor
from hybrid.train.run_folder import RunFolder, TrainResult
from hybrid.train.validation import score, validate
from network.losses import raci_loss
from network.prior import frame_dt_from_stamps
from network.raci_net import RaciNet

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class AuxiliaryWeights:
    """The weights of the terms beyond the pose loss, 0 where the model or the pose frame
    rules a term out (the radar terms live in the radar plane: ``data.pose_frame=radar``)."""

    radar_svd: float
    radar_match: float
    radar_inlier: float
    radar_encoder: float  # the radar encoder's own term (RadarEncoder.auxiliary_loss)
    camera_photometric: float
    radar_half_extent_m: float

    @classmethod
    def from_config(cls, config: Config, is_main: bool = True) -> AuxiliaryWeights:
        tc = config.train
        radar_aux = config.model.use_radar and config.data.pose_frame.value == "radar"
        if tc.aux_radar_match_weight > 0 and not radar_aux and is_main:
            log.warning("train.aux_radar_match_weight is ignored: it needs model.use_radar and "
                        "data.pose_frame=radar")
        if tc.aux_camera_photometric_weight > 0 and not config.model.use_camera and is_main:
            log.warning("train.aux_camera_photometric_weight is ignored: it needs model.use_camera")
        return cls(
            radar_svd=tc.aux_radar_weight if radar_aux else 0.0,
            radar_match=tc.aux_radar_match_weight if radar_aux else 0.0,
            radar_inlier=tc.aux_radar_inlier_weight if radar_aux else 0.0,
            radar_encoder=tc.aux_radar_descriptor_weight if radar_aux else 0.0,
            camera_photometric=tc.aux_camera_photometric_weight if config.model.use_camera else 0.0,
            radar_half_extent_m=0.5 * config.model.radar_px * config.model.radar_res_m,
        )


def radar_aux_target(cfg: Config, target: torch.Tensor) -> torch.Tensor | None:
    """``[t_x, t_y, yaw]`` of the radar-frame target (the SVD pose lives in the radar plane)."""
    if cfg.data.pose_frame.value != "radar":
        return None
    return target[..., [0, 1, 5]]


def batch_terms(net: torch.nn.Module, model: RaciNet, b: dict[str, Any], cfg: Config, aux: AuxiliaryWeights,
                weights: torch.Tensor, use_nll: bool) -> dict[str, torch.Tensor]:
    """The loss terms of one batch (``total`` among them); ``net`` is ``model`` or its DDP wrapper."""
    tc = cfg.train
    out = net(b["radar"], b["camera"], b["imu"], camera_valid=b["camera_valid"],
              radar_valid=b["radar_valid"], frame_dt_s=frame_dt_from_stamps(b["t_us"]),
              R_pose_body=b["R_pose_body"])
    radar_target = radar_aux_target(cfg, b["target"])
    terms = raci_loss(out.pose.float(), b["target"], weights, use_nll, log_var=out.log_var.float(),
                      cov=out.cov.float(), covariance=cfg.model.covariance,
                      radar_pose_aux=out.radar_pose_aux,
                      radar_target=radar_target,
                      radar_aux_weight=aux.radar_svd, nll_weight=tc.nll_weight,
                      nll_detach_pose=tc.nll_detach_pose,
                      radar_matches=(out.radar_keypoints_m, out.radar_pseudo_m),
                      radar_half_extent_m=aux.radar_half_extent_m, radar_match_weight=aux.radar_match,
                      camera=b["camera"], camera_flow=out.camera_flow,
                      camera_frame_valid=out.flags[..., 0] > 0.5,
                      camera_photometric_weight=aux.camera_photometric,
                      radar_inlier_logits=out.radar_inlier_logits,
                      radar_inlier_weight=aux.radar_inlier if out.radar_inlier_logits is not None else 0.0)
    if aux.radar_encoder > 0:
        own = model.radar_encoder.auxiliary_loss(out.radar, radar_target)
        if own is not None:
            terms["radar_desc"] = own
            terms["total"] = terms["total"] + aux.radar_encoder * own
    return terms


def epoch_shard(cfg: Config, n_windows: int, epoch: int, ctx: DistContext) -> list[int]:
    """This rank's windows of epoch ``epoch`` (module docstring)."""
    tc = cfg.train
    gen = torch.Generator().manual_seed(tc.seed * 100_003 + epoch)
    order = torch.randperm(n_windows, generator=gen)
    if tc.max_windows_per_epoch:
        order = order[: tc.max_windows_per_epoch]
    n_per_rank = len(order) // ctx.world_size  # equal shards keep DDP ranks in lock-step
    return order[ctx.rank: n_per_rank * ctx.world_size: ctx.world_size].tolist()


@dataclass
class FullStage:
    """What the epochs of one run share."""

    cfg: Config
    model: RaciNet
    net: torch.nn.Module  # the model, or its DDP wrapper
    optimizer: torch.optim.Optimizer
    weights: torch.Tensor  # the loss weights on the device
    aux: AuxiliaryWeights
    ctx: DistContext
    device: torch.device
    global_step: int = 0

    def train_epoch(self, ds: FrameWindowDataset, epoch: int) -> tuple[dict[str, float], int, float]:
        """One epoch; returns the mean loss terms (over all ranks), the windows seen and the seconds."""
        cfg, tc, ctx = self.cfg, self.cfg.train, self.ctx
        use_nll = epoch >= tc.nll_warmup_epochs
        shard = epoch_shard(cfg, len(ds), epoch, ctx)
        loader = DataLoader(Subset(ds, shard), batch_size=tc.batch_size, shuffle=False,
                            num_workers=tc.num_workers, collate_fn=collate)
        self.net.train()
        t_start, sums, n_batches = time.perf_counter(), {}, 0
        bar = None
        if ctx.is_main:
            from tqdm import tqdm

            bar = tqdm(total=len(loader), desc=f"epoch {epoch + 1}/{tc.epochs}", unit="batch",
                       leave=False, disable=None)
        for step, batch in enumerate(loader):
            b = {k: (v.to(self.device) if isinstance(v, torch.Tensor) else v) for k, v in batch.items()}
            terms = self._step(b, use_nll)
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
        return means, len(shard) * ctx.world_size, elapsed

    def _step(self, b: dict[str, Any], use_nll: bool) -> dict[str, torch.Tensor]:
        """One Adam step on batch ``b`` (linear learning-rate warm-up, optional clipping)."""
        tc = self.cfg.train
        # bf16 autocast (a GPU path): the SVD, inlier fit and gyro integration cast to fp32
        with torch.autocast(device_type=self.device.type, dtype=torch.bfloat16, enabled=tc.autocast_bf16):
            terms = batch_terms(self.net, self.model, b, self.cfg, self.aux, self.weights, use_nll)
        for group in self.optimizer.param_groups:  # linear warm-up
            group["lr"] = tc.lr * lr_factor(self.global_step, tc.lr_warmup_steps)
        self.global_step += 1
        self.optimizer.zero_grad(set_to_none=True)
        terms["total"].backward()
        if tc.grad_clip_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.net.parameters(), tc.grad_clip_norm)
        self.optimizer.step()
        return terms


def resume_run(last_path: Path, model: RaciNet, optimizer: torch.optim.Optimizer, cfg: Config,
               device: torch.device, is_main: bool) -> tuple[int, list[dict[str, Any]], float]:
    """Weights, optimizer and RNG state of ``last.pt``; returns (epochs done, history, best score).

    Raises:
        CheckpointError: no ``last.pt``, or one trained with another model config.
    """
    if not last_path.is_file():
        raise CheckpointError(f"--resume: {last_path} does not exist")
    ckpt = load_checkpoint(last_path, map_location="cpu")
    if config_to_dict(ckpt.config)["model"] != config_to_dict(cfg)["model"]:
        raise CheckpointError(f"--resume: {last_path} was trained with another model config")
    load_model_state(model, ckpt, last_path)
    model.to(device)
    if ckpt.optimizer_state is not None:
        optimizer.load_state_dict(ckpt.optimizer_state)
    history = list((ckpt.metrics or {}).get("history", []))
    best_score = float((ckpt.metrics or {}).get("best_score", math.inf))
    if ckpt.rng_state and "torch" in ckpt.rng_state:
        torch.set_rng_state(ckpt.rng_state["torch"])
    if is_main:
        log.info("resumed from %s after epoch %d", last_path, ckpt.epoch)
    return ckpt.epoch, history, best_score


def train_full(model: RaciNet, cfg: Config, ds: FrameWindowDataset, val_paths: list[Path], run: RunFolder,
               weights: torch.Tensor, ctx: DistContext, device: torch.device, resume: bool) -> TrainResult:
    """Every epoch of the full stage (module docstring), from ``last.pt`` on ``resume``."""
    tc = cfg.train
    optimizer = torch.optim.Adam(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    start_epoch, history, best_score = 0, [], math.inf
    if resume:
        start_epoch, history, best_score = resume_run(run.last, model, optimizer, cfg, device, ctx.is_main)
    run.start_writing()
    # The covariance head gets no gradient during the MSE warm-up (and the score decoder none
    # without the auxiliary loss): DDP must be told some parameters may be unused.
    net = DistributedDataParallel(model, find_unused_parameters=True) if ctx.enabled else model
    stage = FullStage(cfg, model, net, optimizer, weights.to(device), AuxiliaryWeights.from_config(cfg, ctx.is_main),
                      ctx, device)
    stage.global_step = start_epoch * math.ceil(
        (min(len(ds), tc.max_windows_per_epoch or len(ds)) // ctx.world_size) / tc.batch_size)
    for epoch in range(start_epoch, tc.epochs):
        means, n_windows, elapsed = stage.train_epoch(ds, epoch)
        record: dict[str, Any] = {
            "epoch": epoch + 1, "loss": means, "nll": epoch >= tc.nll_warmup_epochs, "seconds": elapsed,
            "samples_per_s": n_windows / max(elapsed, 1e-9),
        }
        if ctx.is_main:
            if val_paths:
                record["val"] = validate(model, cfg, val_paths, device)
            record["score"] = score(record.get("val", {}), means.get("total", math.inf))
            history.append(record)
            is_best = record["score"] < best_score
            best_score = min(best_score, record["score"])
            _save_epoch(run, model, optimizer, cfg, weights, epoch + 1, history, best_score, is_best)
            _log_epoch(record, tc.epochs)
        ctx.barrier()
    return run.result(history, weights.numpy())


def _save_epoch(run: RunFolder, model: RaciNet, optimizer: torch.optim.Optimizer, cfg: Config,
                weights: torch.Tensor, epoch: int, history: list[dict[str, Any]], best_score: float,
                is_best: bool) -> None:
    """``last.pt`` (with the optimizer and RNG state to resume), ``best.pt``, ``history.json``."""
    rng = {"torch": torch.get_rng_state()}
    metrics = {"history": history, "best_score": best_score}
    save_checkpoint(run.last, config=cfg, model_state=model.state_dict(),
                    epoch=epoch, loss_weights=weights,
                    optimizer_state=optimizer.state_dict(), rng_state=rng,
                    metrics=metrics)
    if is_best:
        save_checkpoint(run.best, config=cfg, model_state=model.state_dict(),
                        epoch=epoch, loss_weights=weights, metrics=metrics)
    run.write_history(history)


def _log_epoch(record: dict[str, Any], epochs: int) -> None:
    val = record.get("val", {})
    log.info("epoch %d/%d loss %.4g (%s) %.1f samples/s%s", record["epoch"], epochs,
             record["loss"].get("total", float("nan")), "nll" if record["nll"] else "mse",
             record["samples_per_s"],
             "".join(f" val {k} {val[k]:.4g}" for k in
                     ("t_err_pct", "r_err_deg_per_100m", "frame_t_rmse_m") if k in val))
