"""Temporal model: an LSTM over consecutive fused features, with state carried across calls."""
from __future__ import annotations

import torch
from torch import nn

from network.shapes import check_shape

# (h, c), each (temporal_layers, B, temporal_hidden_dim)
TemporalState = tuple[torch.Tensor, torch.Tensor]


class TemporalLSTM(nn.Module):
    """Window form for training (:meth:`forward`) and a streaming :meth:`step`.

    ``forward(x[:, :W])`` equals ``W`` calls of ``step`` that pass the state along.
    """

    def __init__(self, input_dim: int, hidden_dim: int, layers: int) -> None:
        super().__init__()
        self.input_dim, self.hidden_dim, self.layers = input_dim, hidden_dim, layers
        self.lstm = nn.LSTM(input_dim, hidden_dim, num_layers=layers, batch_first=True)

    def _check_state(self, state: TemporalState | None, batch: int) -> None:
        if state is None:
            return
        if not isinstance(state, tuple) or len(state) != 2:
            raise TypeError(f"temporal state: expected a tuple (h, c), got {type(state).__name__}")
        for name, s in zip(("h", "c"), state):
            check_shape(f"temporal state {name}", s, (self.layers, batch, self.hidden_dim), "(layers, B, hidden)")

    def forward(self, x: torch.Tensor, state: TemporalState | None = None) -> tuple[torch.Tensor, TemporalState]:
        """Args: x ``(B, W, input_dim)``; state or None (zeros). Returns ``(B, W, hidden)``, state."""
        check_shape("fused", x, (None, None, self.input_dim), "(B, W, D)")
        self._check_state(state, x.shape[0])
        out, (h, c) = self.lstm(x, state)
        return out, (h, c)

    def step(self, x: torch.Tensor, state: TemporalState | None = None) -> tuple[torch.Tensor, TemporalState]:
        """One frame. Args: x ``(B, input_dim)``. Returns ``(B, hidden)``, new state."""
        check_shape("fused", x, (None, self.input_dim), "(B, D)")
        out, new_state = self.forward(x[:, None], state)
        return out[:, 0], new_state
