"""A RaCI-Net made ready for training: initialised from ``train.seed``, its IMU normalisation and
output scaling fitted to the training data, the pose-frame rotation of the calibration stored,
and any ``train.init_from`` weights copied in."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch

from hybrid.checkpoint import load_checkpoint
from hybrid.config import Config
from hybrid.data.dataset import FrameWindowDataset, pose_body_rotation
from hybrid.errors import CheckpointError, ConfigError, DataError
from hybrid.train.config import split_init_entry
from network.raci_net import RaciNet

log = logging.getLogger(__name__)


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


def init_from_checkpoints(model: RaciNet, cfg: Config) -> dict[str, str]:
    """Every ``train.init_from`` entry copied into ``model``; returns ``{module: checkpoint}``.

    Raises:
        CheckpointError: an explicit ``PATH:module`` list names a module that is not in both,
            or one module comes from two checkpoints.
    """
    tc = cfg.train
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
    return source


def build_model(cfg: Config, ds: FrameWindowDataset, targets: np.ndarray, imu_samples: np.ndarray,
                resume: bool, is_main: bool) -> RaciNet:
    """The network to train (module docstring); ``init_from`` is skipped on ``resume``, whose
    checkpoint replaces every weight."""
    torch.manual_seed(cfg.train.seed)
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
    if cfg.train.init_from and not resume:
        source = init_from_checkpoints(model, cfg)
        if is_main:
            log.info("initialised %s", ", ".join(f"{m} from {p}" for m, p in source.items()))
    return model
