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


def check_mean_std(name: str, mean, std, size: int, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    """``(mean, std)`` as ``(size,)`` tensors of ``dtype``; ``ValueError`` unless both have that
    shape, are finite and ``std > 0`` (normalisation statistics of the IMU encoder and the heads)."""
    mean = torch.as_tensor(mean, dtype=dtype)
    std = torch.as_tensor(std, dtype=dtype)
    if mean.shape != (size,) or std.shape != (size,):
        raise ValueError(f"{name} normalisation: expected mean and std of shape ({size},), got "
                         f"{tuple(mean.shape)} and {tuple(std.shape)}")
    if not torch.isfinite(mean).all() or not torch.isfinite(std).all() or not (std > 0).all():
        raise ValueError(f"{name} normalisation: expected finite mean and std > 0, got mean={mean.tolist()}, "
                         f"std={std.tolist()}")
    return mean, std
