"""Shape contracts checked at function entry (kornia style): expected versus actual."""
from __future__ import annotations

from typing import Sequence

import torch


def check_shape(name: str, x: torch.Tensor, expected: Sequence[int | None], layout: str) -> None:
    """Raise ``ValueError`` unless ``x`` has ``len(expected)`` dims matching ``expected``.

    Args:
        name: argument name for the message, e.g. ``"radar"``.
        x: the tensor.
        expected: one entry per dim; ``None`` accepts any size.
        layout: the symbolic layout for the message, e.g. ``"(B, W+1, 1, P, P)"``.
    """
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name}: expected a torch.Tensor {layout}, got {type(x).__name__}")
    ok = x.dim() == len(expected) and all(e is None or e == s for e, s in zip(expected, x.shape))
    if not ok:
        want = tuple("*" if e is None else e for e in expected)
        raise ValueError(
            f"{name}: expected shape {layout} = {want}, got {tuple(x.shape)}".replace("'", "")
        )


def check_floating(name: str, x: torch.Tensor) -> None:
    """Raise ``TypeError`` unless ``x`` is a floating-point tensor."""
    if not x.is_floating_point():
        raise TypeError(f"{name}: expected a floating-point tensor, got dtype {x.dtype}")
