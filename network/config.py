"""RaCI-Net sizes and options (owned by network/; extended by the network work)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ModelConfig:
    radar_px: int = 256
    camera_height: int = 256
    camera_width: int = 320
    imu_samples: int = 48
