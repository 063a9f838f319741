"""``hybrid train``: RaCI-Net training with weighted MSE, then Gaussian NLL; KITTI validation.

Data layout: ``DATA/train/<sequence>/`` (required) and ``DATA/val/<sequence>/`` (optional), each
a Boreas-layout sequence (as written by ``hybrid simulate --recipe``).

The run: the folder is checked (``run_folder.py``), the network built and initialised from
``train.seed`` (``model_setup.py``), then one of two stages trains it: ``full`` (every block end
to end, ``full_stage.py``; resumable at an epoch boundary) or ``heads`` (every block after the
frozen encoders, on their cached outputs, ``heads_stage.py``).

Distributed: under ``torchrun --nproc_per_node N hybrid train ...`` each rank takes every N-th
window of the epoch's permutation (gloo on CPU, NCCL on CUDA); rank 0 validates and writes.
"""
from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import torch

from hybrid.checkpoint import save_checkpoint
from hybrid.config import Config
from hybrid.data.dataset import FrameWindowDataset
from hybrid.data.sequence import find_sequences
from hybrid.errors import ConfigError, DataError
from hybrid.train.distributed import DistContext, pick_device
from hybrid.train.full_stage import train_full
from hybrid.train.heads_stage import (encode_sequence, encode_windows, encoding_key, load_encodings,
                                      save_encodings, train_heads)
from hybrid.train.model_setup import build_model, training_statistics
from hybrid.train.run_folder import RunFolder, TrainResult, prepare_run_folder
from network.losses import format_loss_weights, loss_weights
from network.raci_net import RaciNet

log = logging.getLogger(__name__)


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


def train(cfg: Config, data_dir: str | Path, out_dir: str | Path, resume: bool = False,
          overwrite: bool = False) -> TrainResult:
    """Train RaCI-Net; writes ``OUT/last.pt``, ``OUT/best.pt``, ``OUT/history.json``.

    ``OUT`` must be empty or new unless ``resume`` (continue from ``OUT/last.pt``) or
    ``overwrite`` (start again there); see :func:`hybrid.train.run_folder.prepare_run_folder`.
    """
    tc = cfg.train
    out_dir = Path(out_dir)
    prepare_run_folder(out_dir, resume, overwrite, DistContext.from_env().is_main)
    ctx = DistContext.from_env()
    device = pick_device(tc.device, ctx)
    ctx.init(device)
    if tc.threads > 0:
        torch.set_num_threads(tc.threads)
    run = RunFolder(out_dir, cfg, overwrite, ctx.is_main)
    try:
        return _train(cfg, Path(data_dir), run, resume, ctx, device)
    finally:
        run.release()
        ctx.shutdown()


def _train(cfg: Config, data_dir: Path, run: RunFolder, resume: bool, ctx: DistContext,
           device: torch.device) -> TrainResult:
    tc = cfg.train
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
    model = build_model(cfg, ds, targets, imu_samples, resume, ctx.is_main)
    model.to(device)
    if tc.stage == "heads":
        return _train_heads_stage(model, cfg, ds, val_paths, run, weights, ctx)
    return train_full(model, cfg, ds, val_paths, run, weights, ctx, device, resume)


def _train_heads_stage(model: RaciNet, cfg: Config, ds: FrameWindowDataset, val_paths: list[Path],
                       run: RunFolder, weights: torch.Tensor, ctx: DistContext) -> TrainResult:
    """``train.stage=heads`` (``hybrid/train/heads_stage.py``): single process, CPU tensors."""
    if ctx.enabled:
        raise ConfigError("train.stage=heads runs in one process; start it without torchrun")
    model.cpu()
    t0 = time.perf_counter()
    cache_path = Path(cfg.train.heads_cache) if cfg.train.heads_cache else None
    key = encoding_key(model, cfg, [s.root for s in ds.sequences], val_paths)
    cached = load_encodings(cache_path, key, cfg) if cache_path is not None else None
    run.start_writing()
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

    def save(epoch: int, metrics: dict[str, Any], is_best: bool) -> None:
        save_checkpoint(run.last, config=cfg, model_state=model.state_dict(), epoch=epoch,
                        loss_weights=weights, metrics=metrics)
        if is_best:
            save_checkpoint(run.best, config=cfg, model_state=model.state_dict(), epoch=epoch,
                            loss_weights=weights, metrics=metrics)
        run.write_history(metrics["history"])

    history = train_heads(model, cfg, train_enc, val_enc, weights, save)
    return run.result(history, weights.numpy())
