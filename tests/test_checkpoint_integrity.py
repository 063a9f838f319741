"""A checkpoint's weights digest (model_sha256): written at save time, checked at load; NaN/Inf
weights refused; a checkpoint written before the digest existed still loads."""
from __future__ import annotations

import pytest
import torch

import hostile
from hybrid.checkpoint import load_checkpoint, save_checkpoint, state_digest
from hybrid.errors import CheckpointError
from hybrid.pipeline.run_sequence import DEFAULT_CHECKPOINT
from tiny import tiny_config


def _saved(tmp_path):
    state = {"a.weight": torch.arange(6.0).reshape(2, 3), "a.count": torch.tensor(3)}
    return save_checkpoint(tmp_path / "c.pt", config=tiny_config(), model_state=state, epoch=1,
                           loss_weights=torch.ones(6)), state


def test_digest_is_written_and_checked(tmp_path):
    path, state = _saved(tmp_path)
    assert torch.load(path, weights_only=True)["model_sha256"] == state_digest(state)
    assert load_checkpoint(path).epoch == 1
    bad = hostile.checkpoint_bytes_flipped(path, tmp_path / "bad.pt", n_bytes=1)
    with pytest.raises(CheckpointError, match=r"bad\.pt: the weights do not match"):
        load_checkpoint(bad)


def test_digest_depends_on_every_byte_name_and_shape():
    state = {"w": torch.zeros(4)}
    d = state_digest(state)
    assert state_digest({"w": torch.tensor([0.0, 0.0, 0.0, 1e-45])}) != d
    assert state_digest({"v": torch.zeros(4)}) != d
    assert state_digest({"w": torch.zeros(2, 2)}) != d
    assert state_digest({"w": torch.zeros(4)}) == d


def test_nan_weights_name_the_checkpoint(tmp_path):
    path, _ = _saved(tmp_path)
    bad = hostile.checkpoint_nan(path, tmp_path / "nan.pt")
    with pytest.raises(CheckpointError, match=r"nan\.pt: 1 NaN/Inf value\(s\) in the weights \(a\.weight\)"):
        load_checkpoint(bad)


def test_checkpoint_without_digest_loads(tmp_path):
    path, _ = _saved(tmp_path)
    payload = torch.load(path, weights_only=True)
    del payload["model_sha256"]
    torch.save(payload, tmp_path / "old.pt")
    assert load_checkpoint(tmp_path / "old.pt").epoch == 1


def test_shipped_checkpoint_carries_a_matching_digest():
    payload = torch.load(DEFAULT_CHECKPOINT, weights_only=True)
    assert payload["model_sha256"] == state_digest(payload["model"])
    load_checkpoint(DEFAULT_CHECKPOINT)
