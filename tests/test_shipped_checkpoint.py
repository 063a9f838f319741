"""The shipped checkpoint (hybrid/assets/raci_default.pt) loads with this code and carries the
graph settings its MODEL.md describes."""
from __future__ import annotations

import torch

from hybrid.checkpoint import load_model
from network.config import FusionMode
from hybrid.pipeline.run_sequence import DEFAULT_CHECKPOINT


def test_shipped_checkpoint_loads_and_stores_its_graph_settings():
    model, cfg, ckpt = load_model(DEFAULT_CHECKPOINT)
    assert cfg.model.fusion is FusionMode.TWO_STAGE
    assert sum(p.numel() for p in model.parameters()) > 500_000
    g = cfg.graph
    assert (g.learned_error_correlation, g.learned_error_time_constant_s) == (0.8, 1.5)
    assert g.robust_kernel.value == "cauchy" and g.batch_init_lag_s == 10.0 and g.fixed_lag_s == 10.0
    assert "chosen on the val split" in ckpt.metrics["graph_tuning"]
    assert ckpt.optimizer_state is None  # a file to ship, not to resume
    # --set still overrides the stored settings (the session-5 behaviour)
    _, plain, _ = load_model(DEFAULT_CHECKPOINT, overrides=("graph.learned_error_correlation=0",))
    assert plain.graph.learned_error_correlation == 0.0 and plain.graph.fixed_lag_s == 10.0
    assert not any(torch.isnan(p).any() for p in model.parameters())
