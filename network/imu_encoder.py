"""IMU encoder: unidirectional LSTM over the samples of one estimation frame."""
from __future__ import annotations

import torch
from torch import nn

from network.config import ModelConfig
from network.shapes import check_mean_std, check_shape

IMU_CHANNELS = 6  # [acc_b (m/s^2) x3, omega_b (rad/s) x3]


class ImuEncoder(nn.Module):
    """``(B, W, S, 6)`` samples -> ``(B, W, imu_hidden_dim)`` (last hidden state of the top layer).

    Inputs are normalised per channel, ``(x - imu_mean) / imu_std``, with buffers that are part of
    the state_dict; set them from training data with :meth:`set_normalisation` or
    :meth:`fit_normalisation` (defaults: mean 0, std 1).
    """

    imu_mean: torch.Tensor
    imu_std: torch.Tensor

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.register_buffer("imu_mean", torch.zeros(IMU_CHANNELS))
        self.register_buffer("imu_std", torch.ones(IMU_CHANNELS))
        self.lstm = nn.LSTM(IMU_CHANNELS, cfg.imu_hidden_dim, num_layers=cfg.imu_layers, batch_first=True)

    def set_normalisation(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Set the buffers in place. Args: mean, std ``(6,)`` in ``[acc m/s^2, omega rad/s]``."""
        mean, std = check_mean_std("imu", mean, std, IMU_CHANNELS, self.imu_mean.dtype)
        self.imu_mean.copy_(mean)
        self.imu_std.copy_(std)

    def fit_normalisation(self, imu: torch.Tensor, min_std: float = 1e-6) -> None:
        """Set the buffers from training samples ``imu (..., 6)``; std floored at ``min_std``."""
        if imu.shape[-1] != IMU_CHANNELS or imu.numel() == 0:
            raise ValueError(f"imu: expected a non-empty (..., 6) tensor, got {tuple(imu.shape)}")
        flat = imu.reshape(-1, IMU_CHANNELS).double()
        self.set_normalisation(flat.mean(0).float(), flat.std(0, correction=0).clamp_min(min_std).float())

    def forward(self, imu: torch.Tensor) -> torch.Tensor:
        """Args: imu ``(B, W, S, 6)`` ``[acc_b, omega_b]``. Returns ``(B, W, imu_hidden_dim)``."""
        check_shape("imu", imu, (None, None, self.cfg.imu_samples, IMU_CHANNELS), "(B, W, S, 6)")
        batch, n_frames, n_samples, _ = imu.shape
        x = (imu - self.imu_mean) / self.imu_std
        out, _ = self.lstm(x.reshape(batch * n_frames, n_samples, IMU_CHANNELS))
        return out[:, -1].reshape(batch, n_frames, -1)
