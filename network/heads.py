"""Pose head and covariance head.

Component order of the pose and of the covariance (rows/columns): ``[x, y, z, roll, pitch, yaw]``
= ``[t(3) in m, r(3) in rad]`` of the relative pose ``T_k_k1`` in the frame of the training
targets (``DataConfig.pose_frame``: radar by default, or Applanix), with
``R = Rz(yaw) Ry(pitch) Rx(roll)``. ``hybrid/bridge.py`` permutes to GTSAM's ``[rot, trans]``.
"""
from __future__ import annotations

import torch
from torch import nn

from network.config import CovarianceMode
from network.shapes import check_mean_std

POSE_DIM = 6
N_OFF_DIAG = POSE_DIM * (POSE_DIM - 1) // 2  # 15 strictly-lower Cholesky entries


class PoseHead(nn.Module):
    """``(B, W, hidden) -> (B, W, 6)`` ``[t, r]``.

    The MLP predicts the pose in units of the training targets' spread:
    ``pose = pose_mean + pose_std * MLP(h)``. The two buffers (state_dict) are set from the
    training targets with :meth:`set_normalisation` (defaults: mean 0, std 1). Without them the
    last layer must learn outputs that span ~2 m forward and ~1e-3 rad in roll at once, which
    Adam with a small learning rate does not reach in a CPU-sized training budget.

    Residual mode (a pose prior, ``network.prior``): ``pose = prior + pose_std * MLP(h)`` with the
    last layer initialised to zero, so the untrained head returns the prior.
    """

    pose_mean: torch.Tensor
    pose_std: torch.Tensor

    def __init__(self, in_dim: int, hidden_dim: int, residual: bool = False, refine_rotation: bool = True) -> None:
        super().__init__()
        self.residual = residual
        self.refine_rotation = refine_rotation
        self.register_buffer("pose_mean", torch.zeros(POSE_DIM))
        self.register_buffer("pose_std", torch.ones(POSE_DIM))
        self.mlp = nn.Sequential(nn.Linear(in_dim, hidden_dim), nn.LeakyReLU(0.1), nn.Linear(hidden_dim, POSE_DIM))
        if residual:  # an untrained residual head returns the prior exactly
            nn.init.zeros_(self.mlp[-1].weight)
            nn.init.zeros_(self.mlp[-1].bias)

    def set_normalisation(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Set the buffers in place. Args: mean, std ``(6,)`` ``[m x3, rad x3]``; std > 0."""
        mean, std = check_mean_std("pose", mean, std, POSE_DIM, self.pose_mean.dtype)
        self.pose_mean.copy_(mean)
        self.pose_std.copy_(std)

    def forward(self, h: torch.Tensor, prior: torch.Tensor | None = None) -> torch.Tensor:
        """``pose_mean + pose_std * MLP(h)``; in residual mode ``prior + pose_std * MLP(h)``
        (prior ``(B, W, 6)``, required there)."""
        if self.residual:
            if prior is None:
                raise ValueError("PoseHead: a residual head needs the prior pose (B, W, 6)")
            delta = self.pose_std * self.mlp(h)
            if not self.refine_rotation:  # [t, r]: keep the prior's rotation
                delta = torch.cat([delta[..., :3], torch.zeros_like(delta[..., 3:])], dim=-1)
            return prior + delta
        return self.pose_mean + self.pose_std * self.mlp(h)


class CovarianceHead(nn.Module):
    """Covariance of the relative pose from the fusion attention masks.

    ``log σ_i² = clamp(MLP(x)_i, log_var_min, log_var_max)``.
    ``diag``: ``Σ = diag(σ²)``.
    ``full``: ``Σ = D C D`` with ``D = diag(σ)`` and a correlation matrix ``C = L Lᵀ``, where ``L``
    is lower-triangular with ones on the diagonal and ``tanh``-bounded strictly-lower entries (15
    outputs), each row then normalised to unit length. So ``diag(Σ) = σ²`` exactly (``log_var`` keeps
    its clamp), ``Σ`` is symmetric positive definite by construction, and the correlations cannot
    make it numerically singular.

    The MLP output is offset by the buffer ``log_var_offset`` (``2 log`` of the training targets'
    std, set with :meth:`set_target_std`; default 0) so that an untrained head starts at the
    targets' spread rather than at 1 m² and 1 rad² for every component.
    """

    log_var_offset: torch.Tensor

    def __init__(self, in_dim: int, hidden_dim: int, mode: CovarianceMode, log_var_min: float, log_var_max: float) -> None:
        super().__init__()
        self.mode = CovarianceMode(mode)
        self.log_var_min, self.log_var_max = log_var_min, log_var_max
        out_dim = POSE_DIM + (N_OFF_DIAG if self.mode is CovarianceMode.FULL else 0)
        self.register_buffer("log_var_offset", torch.zeros(POSE_DIM))
        self.mlp = nn.Sequential(nn.Linear(in_dim, hidden_dim), nn.LeakyReLU(0.1), nn.Linear(hidden_dim, out_dim))

    def set_target_std(self, std: torch.Tensor) -> None:
        """Offset the log-variances by ``2 log std`` (std ``(6,)`` of the training targets)."""
        _, std = check_mean_std("covariance", torch.zeros(POSE_DIM), std, POSE_DIM, self.log_var_offset.dtype)
        self.log_var_offset.copy_(2.0 * torch.log(std))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Args: x ``(B, W, in_dim)``. Returns log_var ``(B, W, 6)``, cov ``(B, W, 6, 6)``."""
        raw = self.mlp(x)
        log_var = (raw[..., :POSE_DIM] + self.log_var_offset).clamp(self.log_var_min, self.log_var_max)
        if self.mode is CovarianceMode.DIAG:
            return log_var, torch.diag_embed(torch.exp(log_var))
        rows, cols = torch.tril_indices(POSE_DIM, POSE_DIM, offset=-1, device=x.device)
        lower = torch.zeros(*raw.shape[:-1], POSE_DIM, POSE_DIM, dtype=raw.dtype, device=raw.device)
        lower[..., rows, cols] = torch.tanh(raw[..., POSE_DIM:])
        unit = lower + torch.eye(POSE_DIM, dtype=raw.dtype, device=raw.device)
        unit = unit / unit.norm(dim=-1, keepdim=True)  # unit rows -> diag(L Lᵀ) = 1
        corr = unit @ unit.transpose(-1, -2)  # C
        sigma = torch.exp(0.5 * log_var)
        cov = sigma[..., :, None] * corr * sigma[..., None, :]  # Σ = D C D
        return log_var, 0.5 * (cov + cov.transpose(-1, -2))
