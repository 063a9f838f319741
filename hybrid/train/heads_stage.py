"""Staged training, the cheap stage (``train.stage=heads``): fusion, temporal model, heads and
the radar inlier classifier on cached, frozen encoder outputs.

The encoders cost > 99 % of a RaCI-Net forward pass on a CPU (``docs/BENCHMARKS.md``); the
blocks after them ~3 ms per 16 frames. This stage runs the (frozen) encoders once over the
training windows and the validation drives, keeps their outputs in memory
(:class:`EncodedWindows`: ~50 kB per window of 4 frames), then trains the remaining blocks for
many epochs on those tensors, validating each epoch on the cached validation drives with the
same open-loop KITTI metric as the full trainer. The checkpoint holds the whole model (the
frozen encoders included), so ``hybrid evaluate`` / ``run-sequence`` use it as any other.
"""
from __future__ import annotations

import logging
import math
import time
import warnings
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hybrid.config import Config
from hybrid.data.dataset import FrameWindowDataset, collate
from hybrid.engine.inference import consecutive_runs
from hybrid.errors import DataError
from hybrid.train.validation import score, sequence_entry, summarise
from network.losses import raci_loss
from network.prior import frame_dt_from_stamps
from network.radar_correlation import CorrelationFit
from network.outputs import FrameFeatures, StreamCache
from network.radar_encoder import RadarFrames
from network.raci_net import RaciNet

log = logging.getLogger(__name__)

ENCODERS = ("radar_encoder", "camera_encoder", "imu_encoder")


@dataclass
class EncodedWindows:
    """Encoder outputs of windows, stacked on a leading window axis (what ``predict`` needs)."""

    features: dict[str, torch.Tensor]  # (M, W, D_m)
    flags: torch.Tensor  # (M, W, 2)
    imu: torch.Tensor  # (M, W, S, 6)
    frame_dt_s: torch.Tensor  # (M, W)
    R_pose_body: torch.Tensor  # (M, 3, 3)
    target: torch.Tensor  # (M, W, 6)
    radar: dict[str, torch.Tensor]  # RadarFrames.tensors() and the correlation fit (M, W, ...)

    def __len__(self) -> int:
        return int(self.target.shape[0])

    def take(self, idx: torch.Tensor | slice) -> EncodedWindows:
        return EncodedWindows(
            features={k: v[idx] for k, v in self.features.items()}, flags=self.flags[idx], imu=self.imu[idx],
            frame_dt_s=self.frame_dt_s[idx], R_pose_body=self.R_pose_body[idx], target=self.target[idx],
            radar={k: v[idx] for k, v in self.radar.items()},
        )

    def frame_features(self) -> FrameFeatures:
        radar = RadarFrames.from_tensors(self.features["radar"], self.radar) if "radar" in self.features else None
        correlation = None
        if "correlation_translation" in self.radar:
            correlation = CorrelationFit(self.radar["correlation_translation"], self.radar["correlation_quality"])
        return FrameFeatures(features=self.features, flags=self.flags, radar=radar, camera_flow=None,
                             cache=StreamCache(None, None, None, None), radar_correlation=correlation)

    @staticmethod
    def concat(parts: list[EncodedWindows]) -> EncodedWindows:
        first = parts[0]
        return EncodedWindows(
            features={k: torch.cat([p.features[k] for p in parts]) for k in first.features},
            flags=torch.cat([p.flags for p in parts]), imu=torch.cat([p.imu for p in parts]),
            frame_dt_s=torch.cat([p.frame_dt_s for p in parts]),
            R_pose_body=torch.cat([p.R_pose_body for p in parts]),
            target=torch.cat([p.target for p in parts]),
            radar={k: torch.cat([p.radar[k] for p in parts]) for k in first.radar},
        )


@torch.no_grad()
def encode_batch(model: RaciNet, batch: dict[str, Any], cache: StreamCache | None = None
                 ) -> tuple[EncodedWindows, StreamCache]:
    """Run the encoders on one collated batch."""
    frame_dt_s = frame_dt_from_stamps(batch["t_us"])
    frames = model.encode_frames(batch["radar"], batch["camera"], batch["imu"], batch["camera_valid"],
                                 batch["radar_valid"], cache, frame_dt_s, batch["R_pose_body"])
    radar: dict[str, torch.Tensor] = {}
    if frames.radar is not None:
        radar = dict(frames.radar.tensors())
    if frames.radar_correlation is not None:
        radar["correlation_translation"] = frames.radar_correlation.translation
        radar["correlation_quality"] = frames.radar_correlation.quality
    enc = EncodedWindows(features=dict(frames.features), flags=frames.flags, imu=batch["imu"],
                         frame_dt_s=frame_dt_s, R_pose_body=batch["R_pose_body"],
                         target=batch["target"], radar=radar)
    return enc, frames.cache


def encode_windows(model: RaciNet, ds: FrameWindowDataset, batch_size: int = 4) -> EncodedWindows:
    """Encoder outputs of every window of ``ds``."""
    model.eval()
    parts = []
    t0 = time.perf_counter()
    for start in range(0, len(ds), batch_size):
        items = [ds[i] for i in range(start, min(start + batch_size, len(ds)))]
        parts.append(encode_batch(model, collate(items))[0])
        if (start // batch_size) % 25 == 0:
            log.info("encoded %d/%d windows (%.2f windows/s)", start + len(items), len(ds),
                     (start + len(items)) / (time.perf_counter() - t0))
    return EncodedWindows.concat(parts)


@dataclass
class EncodedSequence:
    """A validation drive encoded in the order ``predict_sequence`` runs it."""

    path: Path
    chunks: list[tuple[EncodedWindows, bool]]  # (chunk of one window of n frames, starts a run)
    frames: list


def encode_sequence(model: RaciNet, path: Path, cfg: Config) -> EncodedSequence:
    """Encoder outputs of a whole drive, in chunks of ``train.val_chunk`` frames (as
    :func:`hybrid.engine.inference.predict_sequence` runs it, sharing the first scan's
    encoding across chunks)."""
    model.eval()
    ds = FrameWindowDataset([path], cfg.data, window=1, stride=1)
    frames = ds.frames[0]
    runs = consecutive_runs(frames)
    run_starts = {a for a, _ in runs}
    chunk = cfg.train.val_chunk
    out, cache = [], None
    for a, e in runs:
        for s in range(a, e, chunk):
            if s in run_starts:
                cache = None
            batch = {k: (v[None] if isinstance(v, torch.Tensor) else v)
                     for k, v in ds.load_window(0, s, min(chunk, e - s)).items()}
            enc, cache = encode_batch(model, batch, cache)
            out.append((enc, s in run_starts))
    return EncodedSequence(path=path, chunks=out, frames=frames)


def encoding_key(model: RaciNet, cfg: Config, train_paths: list[Path], val_paths: list[Path]) -> str:
    """What the cached encodings depend on: the encoders' weights, the data settings, the radar
    range mask, the correlation's search range (when the prior uses it) and the drives (sha256)."""
    import hashlib
    import json

    from hybrid.config import config_to_dict

    h = hashlib.sha256()
    for name in ENCODERS + ("missing_radar", "missing_camera"):
        part = getattr(model, name, None)
        tensors = part.state_dict().items() if isinstance(part, torch.nn.Module) else (
            [("", part.detach())] if part is not None else [])
        for key, value in tensors:
            h.update(f"{name}.{key}".encode())
            h.update(value.detach().cpu().contiguous().numpy().tobytes())
    meta = {"data": config_to_dict(cfg)["data"], "range": cfg.model.radar_max_range_m,
            "train": [str(p) for p in train_paths], "val": [str(p) for p in val_paths],
            "val_chunk": cfg.train.val_chunk}
    if model.correlate:  # the encodings then carry the scans' correlation at the gyro's yaw
        meta["radar_correlation_max_shift_m"] = cfg.model.radar_correlation_max_shift_m
    h.update(json.dumps(meta, sort_keys=True).encode())
    return h.hexdigest()


def _predict(model: RaciNet, enc: EncodedWindows, state=None):
    return model.predict(enc.frame_features(), enc.imu, enc.frame_dt_s, enc.R_pose_body, state)


@torch.no_grad()
def validate_encoded(model: RaciNet, cfg: Config, sequences: list[EncodedSequence]) -> dict[str, Any]:
    """The full trainer's validation numbers (``validation.validate``) from cached encodings."""
    model.eval()
    per_seq = []
    for seq in sequences:
        poses, state = [], None
        for enc, new_run in seq.chunks:
            if new_run:
                state = None
            out = _predict(model, enc, state)
            state = out.state
            poses.append(out.pose[0].double().numpy())
        pose = np.concatenate(poses)
        per_seq.append(sequence_entry(seq.path, seq.frames, pose, cfg))
    return summarise(per_seq)


def lr_factor(step: int, warmup_steps: int) -> float:
    """Linear warm-up of the learning rate over ``warmup_steps`` Adam steps, then constant."""
    return 1.0 if warmup_steps <= 0 else min(1.0, (step + 1) / warmup_steps)


def train_heads(model: RaciNet, cfg: Config, train: EncodedWindows, val: list[EncodedSequence],
                weights: torch.Tensor, save, log_every: int = 50) -> list[dict[str, Any]]:
    """Train every block but the encoders on cached encodings; ``save(epoch, metrics, is_best)``
    writes the checkpoints. Returns the per-epoch history."""
    tc = cfg.train
    for name in ENCODERS:
        module = getattr(model, name, None)
        if module is not None:
            module.requires_grad_(False)
    for name in ("missing_radar", "missing_camera"):
        if hasattr(model, name):
            getattr(model, name).requires_grad_(False)
    params = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(params, lr=tc.lr, weight_decay=tc.weight_decay)
    half_extent_m = 0.5 * cfg.model.radar_px * cfg.model.radar_res_m
    radar_plane = cfg.data.pose_frame.value == "radar"
    inlier_weight = tc.aux_radar_inlier_weight if (radar_plane and hasattr(model, "radar_inliers")) else 0.0
    history: list[dict[str, Any]] = []
    best = math.inf
    step = 0
    for epoch in range(tc.epochs):
        use_nll = epoch >= tc.nll_warmup_epochs
        gen = torch.Generator().manual_seed(tc.seed * 100_003 + epoch)
        order = torch.randperm(len(train), generator=gen)
        if tc.max_windows_per_epoch:
            order = order[: tc.max_windows_per_epoch]
        model.train()
        t0, sums, n = time.perf_counter(), {}, 0
        for start in range(0, len(order), tc.batch_size):
            enc = train.take(order[start:start + tc.batch_size])
            out = _predict(model, enc)
            radar_target = enc.target[..., [0, 1, 5]] if radar_plane else None
            terms = raci_loss(out.pose, enc.target, weights, use_nll, log_var=out.log_var, cov=out.cov,
                              covariance=cfg.model.covariance, nll_weight=tc.nll_weight,
                              nll_detach_pose=tc.nll_detach_pose,
                              radar_matches=(out.radar_keypoints_m, out.radar_pseudo_m)
                              if out.radar_keypoints_m is not None else None,
                              radar_target=radar_target, radar_half_extent_m=half_extent_m,
                              radar_inlier_logits=out.radar_inlier_logits, radar_inlier_weight=inlier_weight)
            for group in optimizer.param_groups:
                group["lr"] = tc.lr * lr_factor(step, tc.lr_warmup_steps)
            optimizer.zero_grad(set_to_none=True)
            terms["total"].backward()
            if tc.grad_clip_norm > 0:
                torch.nn.utils.clip_grad_norm_(params, tc.grad_clip_norm)
            optimizer.step()
            step += 1
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach())
            n += 1
        elapsed = time.perf_counter() - t0
        record: dict[str, Any] = {"epoch": epoch + 1, "loss": {k: v / max(n, 1) for k, v in sums.items()},
                                  "nll": use_nll, "seconds": elapsed,
                                  "samples_per_s": len(order) / max(elapsed, 1e-9)}
        if val:
            record["val"] = validate_encoded(model, cfg, val)
        v = record.get("val", {})
        record["score"] = score(v, record["loss"].get("total", math.inf))
        history.append(record)
        is_best = record["score"] < best
        best = min(best, record["score"])
        save(epoch + 1, {"history": history, "best_score": best}, is_best)
        log.info("heads epoch %d/%d loss %.4g (%s) %.0f windows/s%s", epoch + 1, tc.epochs,
                 record["loss"].get("total", float("nan")), "nll" if use_nll else "mse", record["samples_per_s"],
                 "".join(f" val {k} {v[k]:.4g}" for k in ("t_err_pct", "r_err_deg_per_100m", "frame_t_rmse_m")
                         if k in v))
    return history


# --- the encodings cache (train.heads_cache) ------------------------------------------------------
# A path any config can name, so its file is read with torch.load(weights_only=True): only
# tensors, numbers, strings, lists, tuples and dicts come back, never an object whose unpickling
# runs code. The dataclasses above travel as plain dicts of their fields.

HEADS_CACHE_FORMAT = "raci-hybrid-heads-cache/2"


def _plain(enc: EncodedWindows) -> dict[str, Any]:
    return {f.name: getattr(enc, f.name) for f in fields(EncodedWindows)}


def _windows(plain: Any, path: Path) -> EncodedWindows:
    names = {f.name for f in fields(EncodedWindows)}
    if not isinstance(plain, dict) or set(plain) != names:
        raise DataError(f"{path}: train.heads_cache entry is not a set of encoded windows")
    for name, value in plain.items():
        values = value.values() if isinstance(value, dict) else [value]
        if not all(isinstance(v, torch.Tensor) for v in values):
            raise DataError(f"{path}: train.heads_cache field {name!r} holds something other than tensors")
    return EncodedWindows(**plain)


def save_encodings(path: Path, key: str, train: EncodedWindows, val: list[EncodedSequence]) -> None:
    """Write the encodings of a heads stage as plain tensors (atomic: temp file, rename)."""
    import io

    from hybrid.data.fileio import write_bytes_atomic

    payload = {"format": HEADS_CACHE_FORMAT, "key": key, "train": _plain(train),
               "val": [{"path": str(s.path), "chunks": [(_plain(e), bool(n)) for e, n in s.chunks]}
                       for s in val]}
    buf = io.BytesIO()
    torch.save(payload, buf)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(path, buf.getvalue())


def load_encodings(path: Path, key: str, cfg: Config
                   ) -> tuple[EncodedWindows, list[EncodedSequence]] | None:
    """The encodings cached in ``path`` if they were made with ``key``; None when there is no
    file or it holds other encodings (then it is recomputed and rewritten).

    Raises:
        DataError: the file is not a heads cache (unreadable, foreign, or it would have to
            unpickle objects); it is not overwritten, since it may be a user's file.
    """
    if not path.is_file():
        return None
    try:
        with warnings.catch_warnings():  # torch's note on a plain pickle: the error says it all
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for foreign or corrupt files
        first = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise DataError(f"{path}: train.heads_cache is not a readable heads cache, left as it is "
                        f"({type(err).__name__}: {first[:160]}); delete it or name another file") from err
    if not isinstance(payload, dict) or payload.get("format") != HEADS_CACHE_FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise DataError(f"{path}: train.heads_cache holds {found!r:.60}, expected "
                        f"{HEADS_CACHE_FORMAT!r}; delete it or name another file")
    if payload.get("key") != key:
        return None
    try:
        train = _windows(payload["train"], path)
        val = []
        for entry in payload["val"]:
            seq_path = Path(entry["path"])
            frames = FrameWindowDataset([seq_path], cfg.data, window=1, stride=1).frames[0]
            chunks = [(_windows(enc, path), bool(new_run)) for enc, new_run in entry["chunks"]]
            val.append(EncodedSequence(path=seq_path, chunks=chunks, frames=frames))
    except (KeyError, TypeError, ValueError) as err:
        raise DataError(f"{path}: train.heads_cache is incomplete ({type(err).__name__}: {err})") from err
    return train, val
