"""Readers of real spinning-radar recordings, one module per dataset layout (kiss-icp's one
dataloader per dataset), and the detector that tells which layout a folder is.

Every layout module has ``NAME``, ``probe(root) -> str | None`` (None: it is that layout; else
what is missing) and ``open_recording(root) -> RadarRecording`` (:mod:`.base`). A new dataset
is one new module added to :data:`LAYOUTS`.
"""
from __future__ import annotations

from pathlib import Path

from hybrid.data.layouts import boreas, mulran, oxford, radiate
from hybrid.data.layouts.base import RadarRecording
from hybrid.errors import DataError

LAYOUTS = {m.NAME: m for m in (boreas, oxford, mulran, radiate)}

__all__ = ["LAYOUTS", "RadarRecording", "detect_layout", "open_recording"]


def detect_layout(root: str | Path, layout: str | None = None) -> str:
    """The one layout ``root`` matches (``layout`` given: checked to match).

    Raises:
        DataError: one line: the folder is missing, matches no layout (what each one misses),
            matches several (pass ``layout``), or is not the given layout.
    """
    root = Path(root)
    if not root.is_dir():
        raise DataError(f"{root}: radar folder not found")
    if layout is not None:
        if layout not in LAYOUTS:
            raise DataError(f"{root}: unknown layout {layout!r}, expected one of {', '.join(LAYOUTS)}")
        reason = LAYOUTS[layout].probe(root)
        if reason is not None:
            raise DataError(f"{root}: not a {layout} folder: {reason}")
        return layout
    reasons = {name: module.probe(root) for name, module in LAYOUTS.items()}
    matches = [name for name, reason in reasons.items() if reason is None]
    if len(matches) == 1:
        return matches[0]
    if matches:
        raise DataError(f"{root}: matches the layouts {' and '.join(matches)}; pass --layout "
                        f"{'|'.join(matches)}")
    raise DataError(f"{root}: matches no radar layout: "
                    + "; ".join(f"{name}: {reason}" for name, reason in reasons.items()))


def open_recording(root: str | Path, layout: str | None = None) -> RadarRecording:
    """The scans of ``root`` read with its layout's reader (detected unless ``layout`` is given)."""
    root = Path(root)
    return LAYOUTS[detect_layout(root, layout)].open_recording(root)
