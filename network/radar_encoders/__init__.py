"""Radar encoders by name: ``model.radar_encoder`` picks one (as RAFT picks its feature encoder).

Every encoder implements :class:`network.radar_encoder.RadarEncoder`, one file each:
``under_the_radar.py`` (Under the Radar: UNet, keypoints, softmax matcher, weighted SVD and
the paper's post-processor; the default). A new one is a new file with ``make(cfg) ->
RadarEncoder`` and one line in :data:`REGISTRY`.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from network.config import ModelConfig
    from network.radar_encoder import RadarEncoder

# name -> module implementing it (imported only when a network is built: the settings stay torch-free)
REGISTRY = {"under_the_radar": "network.radar_encoders.under_the_radar"}


def make_radar_encoder(cfg: ModelConfig) -> RadarEncoder:
    """The radar encoder ``cfg.radar_encoder`` names, built from ``cfg`` (the name is checked by
    ``ModelConfig``: one member of ``network.config.RadarEncoderName`` per entry here)."""
    return importlib.import_module(REGISTRY[cfg.radar_encoder.value]).make(cfg)
