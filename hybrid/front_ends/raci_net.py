"""RaCI-Net as a front end: a checkpoint's network, one ``RaciNet.step`` per radar frame
(:class:`hybrid.engine.network_step.NetworkStep`, the engine's own step). What it measures is
its config's (:func:`hybrid.bridge.network_measures`: the rotation unless it is the gyro's, the
radar's plane only without the camera).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from hybrid.bridge import network_measures
from hybrid.engine.network_step import NetworkStep


def name_of(checkpoint: str | Path) -> str:
    """A checkpoint's name: its run folder for ``best.pt`` / ``last.pt``, else its stem."""
    path = Path(checkpoint)
    return path.parent.name if path.stem in ("best", "last") else path.stem


def load(checkpoint: str | Path, device: torch.device | str, overrides: tuple[str, ...],
         config_path: str | Path | None) -> tuple[torch.nn.Module, Any]:
    """The network and its effective config (:func:`hybrid.checkpoint.load_model`)."""
    from hybrid.checkpoint import load_model

    model, cfg, _ = load_model(checkpoint, device, overrides, config_path)
    return model, cfg


def make(model: torch.nn.Module, cfg: Any, calib: Any, device: torch.device | str,
         name: str = "raci-net") -> NetworkStep:
    """A fresh step of ``model`` for one drive (no temporal state yet)."""
    from hybrid.engine.smoothing import pose_frame_extrinsic

    return NetworkStep(model, cfg.data, pose_frame_extrinsic(calib, cfg.data), torch.device(device),
                       True, network_measures(cfg.model), name)
