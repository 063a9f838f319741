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
