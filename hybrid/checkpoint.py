"""Checkpoints: plain state_dicts + config + loss weights + normalisation + code version;
:func:`load_model` (a network and its effective config from a checkpoint).

Settings precedence (one rule for every command and every section): the packaged defaults < the
checkpoint's stored config (its ``graph:`` section is the recommended graph for that network) <
the ``--config`` file < ``--set`` overrides; on a checkpoint, a ``--config`` file's ``model:``
entries that differ from the checkpoint's are refused (:func:`effective_config`).

Loading uses ``torch.load(weights_only=True)``: no arbitrary object is ever unpickled (a
checkpoint from elsewhere cannot run code on load). Everything stored is a tensor, a number, a string, or a dict/list of those.

Integrity: ``model_sha256`` (:func:`state_digest`, written at save time) is checked at load, so
bytes changed inside the weights are refused instead of giving a quietly worse network; NaN or
Inf weights are refused too. A checkpoint without a digest loads unverified (logged at debug level).
"""
from __future__ import annotations

import hashlib
import logging
import os
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from hybrid import __version__
from hybrid.config import Config, config_from_dict, config_to_dict
from hybrid.errors import CheckpointError, ConfigError

FORMAT = "raci-hybrid-checkpoint/1"

log = logging.getLogger(__name__)


def state_digest(state: dict[str, torch.Tensor]) -> str:
    """sha256 over every tensor's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(state):
        t = state[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


@dataclass(frozen=True)
class Checkpoint:
    """A loaded checkpoint. ``model_state`` is a plain state_dict."""

    config: Config
    model_state: dict[str, torch.Tensor]
    epoch: int
    loss_weights: torch.Tensor  # (6,) [x, y, z, roll, pitch, yaw]
    code_version: str
    optimizer_state: dict[str, Any] | None = None
    rng_state: dict[str, Any] | None = None
    metrics: dict[str, Any] | None = None


def save_checkpoint(path: str | Path, *, config: Config, model_state: dict[str, torch.Tensor],
                    epoch: int, loss_weights: torch.Tensor,
                    optimizer_state: dict[str, Any] | None = None,
                    rng_state: dict[str, Any] | None = None,
                    metrics: dict[str, Any] | None = None) -> Path:
    """Write a checkpoint atomically (temp file in the same folder, then ``os.replace``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": FORMAT,
        "code_version": __version__,
        "config": config_to_dict(config),
        "model": {k: v.detach().cpu() for k, v in model_state.items()},
        "model_sha256": state_digest(model_state),
        "epoch": int(epoch),
        "loss_weights": loss_weights.detach().cpu().double(),
        "optimizer": optimizer_state,
        "rng": rng_state,
        "metrics": metrics or {},
    }
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        torch.save(payload, tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> Checkpoint:
    """Load a checkpoint without unpickling arbitrary objects.

    Raises:
        CheckpointError: missing/unreadable file, not a raci-hybrid checkpoint, bad config.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    try:
        with warnings.catch_warnings():  # torch's note on a plain pickle: the error says it all
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # torch raises many types for corrupt or foreign files
        first = (str(err).strip().splitlines() or [type(err).__name__])[0]  # unpickler: many lines
        raise CheckpointError(f"{path}: not a readable raci-hybrid checkpoint "
                              f"({type(err).__name__}: {first[:200]})") from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(f"{path}: expected format {FORMAT!r}, found {found!r:.80}")
    kinds = {"config": dict, "model": dict, "epoch": int, "loss_weights": torch.Tensor, "code_version": str}
    for key, kind in kinds.items():
        if not isinstance(payload.get(key), kind) or isinstance(payload.get(key), bool):
            raise CheckpointError(f"{path}: checkpoint entry {key!r} must be a {kind.__name__}, found "
                                  f"{type(payload.get(key)).__name__ if key in payload else 'nothing'}")
    if not all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in payload["model"].items()):
        raise CheckpointError(f"{path}: checkpoint entry 'model' must map names to tensors")
    _check_weights(path, payload["model"], payload.get("model_sha256"))
    try:
        config = config_from_dict(payload["config"])
    except (ConfigError, TypeError, ValueError, AttributeError) as err:
        raise CheckpointError(f"{path}: stored config does not load with this code: {err}") from err
    return Checkpoint(
        config=config,
        model_state=payload["model"],
        epoch=payload["epoch"],
        loss_weights=payload["loss_weights"],
        code_version=payload["code_version"],
        optimizer_state=payload.get("optimizer"),
        rng_state=payload.get("rng"),
        metrics=payload.get("metrics") if isinstance(payload.get("metrics"), dict) else {},
    )


def _check_weights(path: Path, state: dict[str, torch.Tensor], digest: Any) -> None:
    """The stored digest matches the tensors, and every floating tensor is finite."""
    if digest is None:
        log.debug("%s: no model_sha256; the weights are not verified", path)
    elif not isinstance(digest, str) or digest != state_digest(state):
        raise CheckpointError(f"{path}: the weights do not match the checkpoint's model_sha256 "
                              "(the file was changed or damaged after it was written)")
    for name, t in state.items():
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            n_bad = int((~torch.isfinite(t)).sum())
            raise CheckpointError(f"{path}: {n_bad} NaN/Inf value(s) in the weights ({name}); "
                                  "the checkpoint is unusable (a diverged training run?)")


# Buffers added after the first released checkpoints; absent ones take these neutral values.
LEGACY_DEFAULT_BUFFERS = {"pose_head.pose_mean": 0.0, "pose_head.pose_std": 1.0,
                          "covariance_head.log_var_offset": 0.0}


def load_model_state(model: torch.nn.Module, ckpt: Checkpoint, path: str | Path = "") -> None:
    """Load ``ckpt.model_state`` into ``model`` strictly; mismatches become CheckpointError."""
    own = model.state_dict()
    state = dict(ckpt.model_state)
    # A checkpoint without the output normalisation's buffers gets their neutral values (mean 0,
    # std 1, offset 0): heads that predict in the targets' own units.
    for key, value in LEGACY_DEFAULT_BUFFERS.items():
        if key in own and key not in state:
            state[key] = torch.full_like(own[key], value)
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    wrong = sorted(k for k in set(own) & set(state) if tuple(own[k].shape) != tuple(state[k].shape))
    if missing or unexpected or wrong:
        parts = []
        if missing:
            parts.append(f"missing {len(missing)} (e.g. {missing[0]})")
        if unexpected:
            parts.append(f"unexpected {len(unexpected)} (e.g. {unexpected[0]})")
        if wrong:
            k = wrong[0]
            parts.append(f"shape mismatch {len(wrong)} (e.g. {k}: checkpoint "
                         f"{tuple(state[k].shape)} vs model {tuple(own[k].shape)})")
        raise CheckpointError(f"checkpoint {path} does not match the model config: "
                              + "; ".join(parts))
    model.load_state_dict(state, strict=True)


def effective_config(ckpt: Checkpoint | None, config_path: str | Path | None = None,
                     overrides: tuple[str, ...] = ()) -> Config:
    """The config a command runs with (module docstring's precedence), every section from every
    source: without a checkpoint (a classical front end) the packaged defaults < ``config_path``
    < ``overrides``; on a checkpoint its stored config < ``config_path`` < ``overrides``.

    On a checkpoint a ``config_path`` ``model:`` entry that differs from the checkpoint's is
    refused (one line naming the fields): a network's settings are those its weights were
    trained with, and a whole config file (``configs/default.yaml``...) would change them
    unnoticed; ``--set model.KEY=VALUE`` changes one on purpose. ``data:`` sizes that no longer
    fit the network are refused by :class:`hybrid.config.Config`'s own check.

    Every section of ``config_path`` is checked for unknown keys in both cases (a typo such as
    ``grpah:`` is refused, naming the file), before anything is applied.

    Raises:
        ConfigError: unknown keys, wrong types, a refused section as above.
    """
    from hybrid.config import load_config, resolve_config_file
    from hybrid.configio import check_known_keys, merge, parse_overrides, read_yaml

    if ckpt is None:
        return load_config(config_path, overrides)
    raw = config_to_dict(ckpt.config)
    if config_path is not None:
        file = resolve_config_file(config_path)
        extra = read_yaml(file)
        # Every section is checked before any applies: a typo ('grpah:') must not be ignored.
        check_known_keys(Config, extra, str(file))
        _refuse_model_changes(ckpt.config, extra.get("model"), config_path)
        raw = merge(raw, {k: v for k, v in extra.items() if k != "model"})
    raw = merge(raw, parse_overrides(list(overrides)))
    return config_from_dict(raw)


def _refuse_model_changes(stored: Config, model: Any, config_path: str | Path) -> None:
    """Raises ConfigError when the ``model:`` section of a config file changes a stored field."""
    if not model:
        return
    from hybrid.configio import build_dataclass, merge
    from network.config import ModelConfig

    if not isinstance(model, dict):
        raise ConfigError(f"{config_path}: model: must be a mapping, got {type(model).__name__}")
    own = config_to_dict(stored)["model"]
    asked = build_dataclass(ModelConfig, merge(own, model), "model")
    changed = [k for k in sorted(model) if getattr(asked, k) != getattr(stored.model, k)]
    if changed:
        raise ConfigError(f"{config_path}: model.{', model.'.join(changed)} differ(s) from the "
                          "checkpoint's: a network runs with the settings it was trained with "
                          "(drop them from the file, or --set model.KEY=VALUE to change one on "
                          "purpose)")


def load_model(checkpoint: str | Path, device: torch.device | str = "cpu",
               overrides: tuple[str, ...] = (), config_path: str | Path | None = None):
    """A trained RaCI-Net and its effective config (:func:`effective_config`) from a checkpoint.

    Overrides of ``model.*`` or size fields of ``data.*`` that would not fit the stored weights
    are rejected by the strict state_dict load.

    Returns:
        (model in eval mode on ``device``, Config, Checkpoint)
    """
    from network.raci_net import RaciNet

    ckpt = load_checkpoint(checkpoint, map_location="cpu")
    cfg = effective_config(ckpt, config_path, overrides)
    model = RaciNet(cfg.model)
    load_model_state(model, ckpt, checkpoint)
    model.to(torch.device(device)).eval()
    return model, cfg, ckpt
