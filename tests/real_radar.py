"""The real-radar pieces of ``../shared/real-radar`` (or ``RACI_REAL_RADAR``) for the tests that
read them; a test skips with the reason where a piece is absent (they are never committed)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REAL = Path(os.environ.get("RACI_REAL_RADAR",
                           Path(__file__).resolve().parents[1] / ".." / "shared" / "real-radar"))


def real(name: str) -> Path:
    """The folder of piece ``name``, or a skip naming it."""
    path = REAL / name
    if not path.is_dir():
        pytest.skip(f"real radar piece {path} is absent (set RACI_REAL_RADAR to the folder holding "
                    f"oxford-robotcar-tiny/, boreas-rt-frame/, mulran-frames/, radiate-tiny-foggy/)")
    return path
