"""Simulator settings (owned by hybrid/sim/)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SimConfig:
    seed: int = 0
