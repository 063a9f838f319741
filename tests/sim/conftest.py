"""Shared fixtures of the simulator tests: tiny sequences, simulated once per test run."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from hybrid.sim.config import ImuNoiseConfig, SimConfig
from hybrid.sim.recipe import load_recipe

REPO = Path(__file__).resolve().parents[2]
TINY_RECIPE = REPO / "configs" / "sim" / "tiny.yaml"
DEMO_SEQ = "boreas-2021-08-05-13-34"


@pytest.fixture(scope="session")
def tiny_cfg() -> SimConfig:
    """Small sensors (configs/sim/tiny.yaml), one process per sequence."""
    return dataclasses.replace(load_recipe(TINY_RECIPE).sim, workers=1)


@pytest.fixture(scope="session")
def tiny_seq(tmp_path_factory, tiny_cfg) -> Path:
    """A 30 m procedural drive in snow with every sensor (default noise)."""
    from hybrid.sim.writer import simulate_sequence

    return simulate_sequence(tmp_path_factory.mktemp("sim"), "procedural:30", "snow", 7, tiny_cfg)


@pytest.fixture(scope="session")
def noiseless_seq(tmp_path_factory, tiny_cfg) -> Path:
    """A 50 m piece of a real Boreas drive (a 90 deg turn, ~8 s) with a perfect IMU."""
    from hybrid.sim.writer import simulate_sequence

    cfg = dataclasses.replace(tiny_cfg, imu=ImuNoiseConfig.noiseless())
    return simulate_sequence(tmp_path_factory.mktemp("sim"), f"boreas-demo:{DEMO_SEQ}:400:50",
                             "sunny", 3, cfg)
