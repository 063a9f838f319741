"""RAFT update operator: motion encoder, ConvGRU, flow head (small variant, sizes from config)."""
from __future__ import annotations

import torch
from torch import nn

from network.config import ModelConfig

_FLOW_CH = 2


class MotionEncoder(nn.Module):
    """Correlation features + current flow -> motion features (``motion_dim + 2`` channels)."""

    def __init__(self, corr_channels: int, motion_dim: int) -> None:
        super().__init__()
        self.conv_corr = nn.Conv2d(corr_channels, 2 * motion_dim, 1)
        self.conv_flow1 = nn.Conv2d(_FLOW_CH, motion_dim, 7, padding=3)
        self.conv_flow2 = nn.Conv2d(motion_dim, motion_dim, 3, padding=1)
        self.conv_out = nn.Conv2d(3 * motion_dim, motion_dim, 3, padding=1)
        self.act = nn.ReLU(inplace=True)
        self.out_channels = motion_dim + _FLOW_CH

    def forward(self, corr: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
        c = self.act(self.conv_corr(corr))
        f = self.act(self.conv_flow2(self.act(self.conv_flow1(flow))))
        return torch.cat([self.act(self.conv_out(torch.cat([c, f], dim=1))), flow], dim=1)


class ConvGRU(nn.Module):
    """Convolutional GRU: ``h' = (1 - z) h + z tanh(W_q [r h, x])``."""

    def __init__(self, hidden_dim: int, input_dim: int) -> None:
        super().__init__()
        self.conv_z = nn.Conv2d(hidden_dim + input_dim, hidden_dim, 3, padding=1)
        self.conv_r = nn.Conv2d(hidden_dim + input_dim, hidden_dim, 3, padding=1)
        self.conv_q = nn.Conv2d(hidden_dim + input_dim, hidden_dim, 3, padding=1)

    def forward(self, h: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        hx = torch.cat([h, x], dim=1)
        z = torch.sigmoid(self.conv_z(hx))  # update gate
        r = torch.sigmoid(self.conv_r(hx))  # reset gate
        q = torch.tanh(self.conv_q(torch.cat([r * h, x], dim=1)))  # candidate
        return (1 - z) * h + z * q


class UpdateBlock(nn.Module):
    """One RAFT iteration: ``h(t+1) = GRU(h(t), [context, motion])``, ``Δflow = head(h(t+1))``."""

    def __init__(self, cfg: ModelConfig, corr_channels: int) -> None:
        super().__init__()
        self.motion = MotionEncoder(corr_channels, cfg.camera_motion_dim)
        gru_input_dim = cfg.camera_context_dim + self.motion.out_channels
        self.gru = ConvGRU(cfg.camera_hidden_dim, gru_input_dim)
        self.flow_head = nn.Sequential(
            nn.Conv2d(cfg.camera_hidden_dim, cfg.camera_hidden_dim, 3, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(cfg.camera_hidden_dim, _FLOW_CH, 3, padding=1),
        )

    def forward(
        self, hidden: torch.Tensor, context: torch.Tensor, corr: torch.Tensor, flow: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """All maps ``(B, *, h, w)`` at 1/8 resolution; returns (new hidden, Δflow ``(B, 2, h, w)``)."""
        motion = self.motion(corr, flow)
        hidden = self.gru(hidden, torch.cat([context, motion], dim=1))
        return hidden, self.flow_head(hidden)
