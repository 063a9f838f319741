"""Training: runs end to end on simulated data, checkpoints round-trip, resume == uninterrupted,
DDP with two gloo processes, and clear errors for bad checkpoints / data."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from hybrid.errors import CheckpointError, DataError
from hybrid.train.checkpoint import load_checkpoint, load_model_state, save_checkpoint
from hybrid.train.trainer import train
from network.raci_net import RaciNet
from tiny import tiny_config, write_tiny_config

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _threads():
    torch.set_num_threads(1)


def test_training_writes_checkpoints_and_history(tiny_checkpoint):
    ckpt = load_checkpoint(tiny_checkpoint)
    assert ckpt.epoch == 1
    assert ckpt.config == tiny_config()
    assert ckpt.loss_weights.shape == (6,) and torch.all(ckpt.loss_weights > 0)
    history = ckpt.metrics["history"]
    assert history[0]["val"]["frame_t_rmse_m"] > 0  # validated on the val split
    assert (tiny_checkpoint.parent / "history.json").is_file()
    assert (tiny_checkpoint.parent / "best.pt").is_file()
    # IMU normalisation from the training data is part of the state_dict
    assert not torch.allclose(ckpt.model_state["imu_encoder.imu_std"], torch.ones(6))


def test_checkpoint_round_trip(tmp_path):
    cfg = tiny_config()
    torch.manual_seed(3)
    model = RaciNet(cfg.model)
    path = save_checkpoint(tmp_path / "c.pt", config=cfg, model_state=model.state_dict(), epoch=4,
                           loss_weights=torch.arange(1.0, 7.0))
    ckpt = load_checkpoint(path)
    assert ckpt.config == cfg and ckpt.epoch == 4
    other = RaciNet(cfg.model)
    load_model_state(other, ckpt, path)
    for k, v in model.state_dict().items():
        assert torch.equal(v, other.state_dict()[k]), k
    assert oct(path.stat().st_mode & 0o777) == "0o644"
    assert not list(tmp_path.glob(".*tmp"))  # atomic: no temp file left behind


def test_checkpoint_that_does_not_match_the_config(tmp_path):
    cfg = tiny_config()
    path = save_checkpoint(tmp_path / "c.pt", config=cfg, model_state=RaciNet(cfg.model).state_dict(),
                           epoch=1, loss_weights=torch.ones(6))
    bigger = tiny_config(model={"temporal_hidden_dim": 24})
    with pytest.raises(CheckpointError, match="does not match the model config: shape mismatch"):
        load_model_state(RaciNet(bigger.model), load_checkpoint(path), path)


@pytest.mark.parametrize("content", [b"", b"not a checkpoint at all", None])
def test_bad_checkpoint_files(tmp_path, content):
    path = tmp_path / "bad.pt"
    if content is None:
        torch.save({"format": "something-else"}, path)
    else:
        path.write_bytes(content)
    with pytest.raises(CheckpointError, match="bad.pt"):
        load_checkpoint(path)
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "missing.pt")


def test_checkpoint_loading_never_unpickles_objects(tmp_path):
    class Evil:
        def __reduce__(self):
            return (os.system, ("echo pwned",))

    path = tmp_path / "evil.pt"
    torch.save({"format": "raci-hybrid-checkpoint/1", "config": Evil()}, path)
    with pytest.raises(CheckpointError):
        load_checkpoint(path)


def test_resume_equals_uninterrupted(tmp_path, tiny_dataset):
    cfg2 = tiny_config(train={"epochs": 2})
    straight = train(cfg2, tiny_dataset, tmp_path / "straight")
    first = train(tiny_config(train={"epochs": 1}), tiny_dataset, tmp_path / "resumed")
    assert first.history[-1]["epoch"] == 1
    resumed = train(cfg2, tiny_dataset, tmp_path / "resumed", resume=True)
    assert [h["epoch"] for h in resumed.history] == [1, 2]
    a = load_checkpoint(straight.last).model_state
    b = load_checkpoint(resumed.last).model_state
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=1e-6, msg=k)


def test_resume_without_checkpoint_and_bad_data(tmp_path, tiny_dataset):
    with pytest.raises(CheckpointError, match="does not exist"):
        train(tiny_config(), tiny_dataset, tmp_path / "none", resume=True)
    with pytest.raises(DataError, match="train/"):
        train(tiny_config(), tmp_path, tmp_path / "out")


def test_ddp_two_processes_with_torchrun(tmp_path, tiny_dataset):
    cfg_path = write_tiny_config(tmp_path / "tiny.yaml", train={"max_windows_per_epoch": 4})
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "hybrid.cli", "train", "--config", str(cfg_path), "--data", str(tiny_dataset),
           "--out", str(tmp_path / "ddp")]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = load_checkpoint(tmp_path / "ddp" / "last.pt")
    hist = ckpt.metrics["history"][0]
    # each rank took half of the 4 windows: 2 x 1 batch of 2
    assert hist["epoch"] == 1 and hist["loss"]["total"] > 0
