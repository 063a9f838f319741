"""Fusion of the modality features: two-stage attention (RaCI-Net), soft fusion, concatenation.

Modalities are named ``"imu"`` (I), ``"radar"`` (M, millimetre wave) and ``"camera"`` (V); the
fused vector is always ordered ``[z_I; z_M; z_V]`` (disabled modalities are left out).

Every fusion block also receives ``flags (B, W, 2)`` = ``[camera_valid, radar_valid]`` as floats,
so that it can react to a missing sensor: they are appended to the input of every cross-attention
mask (two-stage) and of the soft mask. Masks are returned (``dict`` of ``(B, W, D_m)`` in [0, 1]),
they feed the covariance head. With a pose prior (``network.prior``) the flags are followed by
the prior's quality numbers (``n_flags = 2 + network.inliers.N_QUALITY``), so the masks can
weigh a modality by how well the radar fit went.
"""
from __future__ import annotations

import torch
from torch import nn

from network.shapes import check_shape

MODALITY_ORDER = ("imu", "radar", "camera")
N_FLAGS = 2  # [camera_valid, radar_valid]


def _ordered(features: dict[str, torch.Tensor]) -> list[str]:
    names = [m for m in MODALITY_ORDER if m in features]
    if len(names) != len(features) or not names:
        raise ValueError(f"fusion: expected features named from {MODALITY_ORDER}, got {sorted(features)}")
    return names


def _check_inputs(features: dict[str, torch.Tensor], dims: dict[str, int], flags: torch.Tensor,
                  n_flags: int = N_FLAGS) -> None:
    if sorted(features) != sorted(dims):
        raise ValueError(f"fusion: expected modalities {sorted(dims)}, got {sorted(features)}")
    first = next(iter(features.values()))
    batch, n_frames = first.shape[:2]
    for name, z in features.items():
        check_shape(f"{name} feature", z, (batch, n_frames, dims[name]), "(B, W, D_m)")
    check_shape("flags", flags, (batch, n_frames, n_flags), f"(B, W, {n_flags})")


class _MaskMLP(nn.Sequential):
    """``a = sigmoid(FC2(LeakyReLU(FC1(x))))``."""

    def __init__(self, in_dim: int, hidden_dim: int, out_dim: int) -> None:
        super().__init__(nn.Linear(in_dim, hidden_dim), nn.LeakyReLU(0.1), nn.Linear(hidden_dim, out_dim), nn.Sigmoid())


class TwoStageAttentionFusion(nn.Module):
    """Self-attention per modality, then cross-attention from the other modalities (milliEgo).

    Stage 1: ``a_m = sigmoid(FC2(LeakyReLU(FC1(z_m))))``, ``z~_m = a_m ⊙ z_m``.
    Stage 2: ``a_{others→m} = sigmoid(FC2(LeakyReLU(FC1(⊕_{n≠m} z~_n ⊕ flags))))``,
    ``z¯_m = a_{others→m} ⊙ z~_m``. Output ``[z¯_I; z¯_M; z¯_V]``.
    Masks: ``self_<m>`` and ``cross_<m>``. With a single modality the cross mask sees only the flags.
    """

    def __init__(self, dims: dict[str, int], hidden_dim: int, n_flags: int = N_FLAGS) -> None:
        super().__init__()
        self.dims = dict(dims)
        self.names = _ordered(self.dims)
        self.n_flags = n_flags
        self.self_attention = nn.ModuleDict({m: _MaskMLP(d, hidden_dim, d) for m, d in self.dims.items()})
        self.cross_attention = nn.ModuleDict({
            m: _MaskMLP(sum(self.dims[n] for n in self.names if n != m) + n_flags, hidden_dim, d)
            for m, d in self.dims.items()
        })
        self.out_dim = sum(self.dims.values())
        self.mask_dim = 2 * self.out_dim

    def forward(self, features: dict[str, torch.Tensor], flags: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        _check_inputs(features, self.dims, flags, self.n_flags)
        masks: dict[str, torch.Tensor] = {}
        # stage 1: z~_m = a_m ⊙ z_m
        z_self = {}
        for m in self.names:
            masks[f"self_{m}"] = self.self_attention[m](features[m])
            z_self[m] = masks[f"self_{m}"] * features[m]
        # stage 2: z¯_m = a_{others→m} ⊙ z~_m
        fused = []
        for m in self.names:
            others = [z_self[n] for n in self.names if n != m] + [flags]
            masks[f"cross_{m}"] = self.cross_attention[m](torch.cat(others, dim=-1))
            fused.append(masks[f"cross_{m}"] * z_self[m])
        return torch.cat(fused, dim=-1), masks


class SoftFusion(nn.Module):
    """Chen et al. 2019: ``z = [z_I; z_M; z_V]``, ``s = sigmoid(Linear(z ⊕ flags))``, output ``s ⊙ z``."""

    def __init__(self, dims: dict[str, int], hidden_dim: int, n_flags: int = N_FLAGS) -> None:
        super().__init__()
        del hidden_dim  # one linear layer, as in the paper
        self.dims = dict(dims)
        self.names = _ordered(self.dims)
        self.n_flags = n_flags
        self.out_dim = sum(self.dims.values())
        self.mask = nn.Sequential(nn.Linear(self.out_dim + n_flags, self.out_dim), nn.Sigmoid())
        self.mask_dim = self.out_dim

    def forward(self, features: dict[str, torch.Tensor], flags: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        _check_inputs(features, self.dims, flags, self.n_flags)
        z = torch.cat([features[m] for m in self.names], dim=-1)
        soft = self.mask(torch.cat([z, flags], dim=-1))
        return soft * z, {"soft": soft}


class ConcatFusion(nn.Module):
    """Plain concatenation ``[z_I; z_M; z_V]``; no masks (``mask_dim = 0``)."""

    def __init__(self, dims: dict[str, int], hidden_dim: int, n_flags: int = N_FLAGS) -> None:
        super().__init__()
        del hidden_dim
        self.dims = dict(dims)
        self.names = _ordered(self.dims)
        self.n_flags = n_flags
        self.out_dim = sum(self.dims.values())
        self.mask_dim = 0

    def forward(self, features: dict[str, torch.Tensor], flags: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        _check_inputs(features, self.dims, flags, self.n_flags)
        return torch.cat([features[m] for m in self.names], dim=-1), {}
