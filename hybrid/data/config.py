"""Reader settings (owned by hybrid/data/)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class DataConfig:
    radar_cart_px: int = 256
    radar_cart_res_m: float = 0.5
    camera_height: int = 256
    camera_width: int = 320
    imu_samples: int = 48
    window: int = 4
