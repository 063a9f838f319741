"""Shared fixtures: where the real Boreas demo data lives (shared/ beside the checkout)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def demo_root() -> Path | None:
    """``shared/boreas-demo`` beside the checkout (CI lays it there), or $RACI_BOREAS_DEMO."""
    env = os.environ.get("RACI_BOREAS_DEMO")
    for cand in ([Path(env)] if env else []) + [REPO.parent / "shared" / "boreas-demo",
                                                 REPO / "shared" / "boreas-demo"]:
        if cand.is_dir():
            return cand
    return None


@pytest.fixture(scope="session")
def boreas_demo() -> Path:
    root = demo_root()
    if root is None:
        pytest.skip("shared/boreas-demo is not available beside the checkout")
    return root


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> Path:
    """configs/sim/tiny.yaml simulated once per test run: train/ val/ test/ splits."""
    from tiny import simulate_tiny_dataset

    return simulate_tiny_dataset(tmp_path_factory.mktemp("tinyds"))


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory, tiny_dataset) -> Path:
    """A tiny RaCI-Net trained for one epoch (MSE then NLL) by the real trainer."""
    import torch

    from hybrid.train.trainer import train
    from tiny import tiny_config

    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("tinyrun")
    result = train(tiny_config(), tiny_dataset, out)
    return result.last


@pytest.fixture(scope="session")
def long_tiny_sequence(tmp_path_factory) -> Path:
    """A 130 m drive with tiny sensors: long enough for 100 m KITTI segments."""
    from hybrid.sim.writer import simulate_sequence
    from tiny import tiny_sim_config

    return simulate_sequence(tmp_path_factory.mktemp("long"), "boreas-demo:boreas-2021-08-05-13-34:600:130",
                             "sunny", 11, tiny_sim_config())
