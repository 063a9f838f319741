"""The project's configuration: one frozen dataclass per section, composed into :class:`Config`.

Each section is defined next to the code it configures; this module only composes them and
loads YAML files from ``configs/`` (``configs/default.yaml`` for CPU work, ``configs/paper.yaml``
for the Boreas-scale network; in an installed wheel the same files are package data, see
:mod:`hybrid.config_files`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graphs.config import GraphConfig
from hybrid.config_files import CONFIG_DIR, DEFAULT_CONFIG, resolve_config_file  # noqa: F401
from hybrid.configio import build_dataclass, check_known_keys, merge, parse_overrides, read_yaml, to_dict
from hybrid.data.config import DataConfig
from hybrid.ros.config import RosConfig
from hybrid.sim.config import SimConfig
from hybrid.train.config import TrainConfig
from network.config import ModelConfig


@dataclass(frozen=True)
class Config:
    """All settings of a run. Sizes of the network derive from ``data`` where they must agree."""

    data: DataConfig = field(default_factory=DataConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    ros: RosConfig = field(default_factory=RosConfig)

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

    ``path`` may also name a shipped config (``paper``, ``configs/paper.yaml``) from any folder.

    Raises:
        ConfigError: unknown keys (listed), wrong types, unreadable file.
    """
    file = resolve_config_file(path) if path is not None else DEFAULT_CONFIG
    raw: dict[str, Any] = read_yaml(file)
    check_known_keys(Config, raw, str(file))  # an unknown key is named with its file
    raw = merge(raw, parse_overrides(list(overrides)))
    return build_dataclass(Config, raw)


def config_from_dict(raw: dict[str, Any]) -> Config:
    """Rebuild a Config from its plain-dict form (as stored in checkpoints)."""
    return build_dataclass(Config, raw)


def config_to_dict(cfg: Config) -> dict[str, Any]:
    return to_dict(cfg)
