"""The project's configuration: one frozen dataclass per section, composed into :class:`Config`.

Each section is defined next to the code it configures; this module only composes them and
loads YAML files from ``configs/`` (``configs/default.yaml`` for CPU work, ``configs/paper.yaml``
for the Boreas-scale network).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graphs.config import GraphConfig
from hybrid.configio import build_dataclass, merge, parse_overrides, read_yaml, to_dict
from hybrid.data.config import DataConfig
from hybrid.sim.config import SimConfig
from hybrid.train.config import TrainConfig
from network.config import ModelConfig

REPO_ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = REPO_ROOT / "configs"
DEFAULT_CONFIG = CONFIG_DIR / "default.yaml"


@dataclass(frozen=True)
class Config:
    """All settings of a run. Sizes of the network derive from ``data`` where they must agree."""

    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    sim: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self) -> None:
        # The network's input sizes must be the reader's output sizes (one truth, checked once).
        pairs = {
            "radar_cart_px / radar_px": (self.data.radar_cart_px, self.model.radar_px),
            "radar_cart_res_m / radar_res_m": (self.data.radar_cart_res_m, self.model.radar_res_m),
            "camera_height": (self.data.camera_height, self.model.camera_height),
            "camera_width": (self.data.camera_width, self.model.camera_width),
            "imu_samples": (self.data.imu_samples, self.model.imu_samples),
        }
        bad = [f"data/model {k}: {a} vs {b}" for k, (a, b) in pairs.items() if a != b]
        if bad:
            raise ValueError("the model's input sizes must equal the data config: " + "; ".join(bad))


def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Load a YAML config (default: ``configs/default.yaml``) and apply ``--set`` overrides.

    Raises:
        ConfigError: unknown keys (listed), wrong types, unreadable file.
    """
    raw: dict[str, Any] = read_yaml(path if path is not None else DEFAULT_CONFIG)
    raw = merge(raw, parse_overrides(list(overrides)))
    return build_dataclass(Config, raw)


def config_from_dict(raw: dict[str, Any]) -> Config:
    """Rebuild a Config from its plain-dict form (as stored in checkpoints)."""
    return build_dataclass(Config, raw)


def config_to_dict(cfg: Config) -> dict[str, Any]:
    return to_dict(cfg)
