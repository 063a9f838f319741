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
from hybrid.checkpoint import load_checkpoint, load_model_state, save_checkpoint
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
    # the effective config beside the checkpoints, loadable again
    from hybrid.config import load_config

    assert load_config(tiny_checkpoint.parent / "config.yaml") == tiny_config()
    # IMU normalisation from the training data is part of the state_dict
    assert not torch.allclose(ckpt.model_state["imu_encoder.imu_std"], torch.ones(6))
    # ... and so is the pose head's output normalisation (training targets' mean and spread)
    assert ckpt.model_state["pose_head.pose_mean"][0] > 0.1  # the tiny drive moves forward
    assert torch.all(ckpt.model_state["pose_head.pose_std"] >= 1e-4)
    torch.testing.assert_close(ckpt.model_state["covariance_head.log_var_offset"],
                               2 * torch.log(ckpt.model_state["pose_head.pose_std"]))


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


def test_checkpoint_without_the_output_normalisation_loads(tmp_path):
    """A state_dict without the head buffers loads with their neutral defaults (mean 0, std 1,
    offset 0: heads without output scaling); any other missing key is still an error."""
    cfg = tiny_config()
    model = RaciNet(cfg.model)
    state = {k: v for k, v in model.state_dict().items()
             if k not in ("pose_head.pose_mean", "pose_head.pose_std", "covariance_head.log_var_offset")}
    path = save_checkpoint(tmp_path / "old.pt", config=cfg, model_state=state, epoch=1,
                           loss_weights=torch.ones(6))
    other = RaciNet(cfg.model)
    other.pose_head.set_normalisation(torch.ones(6), torch.full((6,), 2.0))
    load_model_state(other, load_checkpoint(path), path)
    assert torch.equal(other.pose_head.pose_mean, torch.zeros(6))
    assert torch.equal(other.pose_head.pose_std, torch.ones(6))
    del state["temporal.lstm.weight_ih_l0"]
    path = save_checkpoint(tmp_path / "broken.pt", config=cfg, model_state=state, epoch=1,
                           loss_weights=torch.ones(6))
    with pytest.raises(CheckpointError, match=r"missing 1 \(e.g. temporal.lstm.weight_ih_l0\)"):
        load_model_state(RaciNet(cfg.model), load_checkpoint(path), path)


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


# ---------------------------------------------------------------- staged training (init_from)
def _saved(tmp_path, name, cfg, seed):
    torch.manual_seed(seed)
    model = RaciNet(cfg.model)
    path = save_checkpoint(tmp_path / name, config=cfg, model_state=model.state_dict(), epoch=1,
                           loss_weights=torch.ones(6))
    return model, path


def test_init_from_copies_only_the_named_modules(tmp_path):
    from hybrid.train.model_setup import init_modules_from

    imu_cfg = tiny_config(model={"use_radar": False, "use_camera": False})
    imu_model, imu_path = _saved(tmp_path, "imu.pt", imu_cfg, seed=1)
    full = RaciNet(tiny_config().model)
    before = {k: v.clone() for k, v in full.state_dict().items()}
    copied = init_modules_from(full, imu_path, ("radar_encoder", "camera_encoder", "imu_encoder"))
    assert copied == ["imu_encoder"]  # the IMU-only checkpoint has no radar/camera encoder
    after = full.state_dict()
    for k, v in after.items():
        if k.startswith("imu_encoder."):
            assert torch.equal(v, imu_model.state_dict()[k]), k
        else:
            assert torch.equal(v, before[k]), k  # fusion, temporal, heads keep their init


def test_init_from_errors(tmp_path):
    from hybrid.train.model_setup import init_modules_from

    _, other_path = _saved(tmp_path, "wide.pt", tiny_config(model={"imu_hidden_dim": 12}), seed=1)
    with pytest.raises(CheckpointError, match=r"wide.pt: imu_encoder.lstm.weight_ih_l0 is \(48, 6\) in the "
                                              r"checkpoint, \(\d+, 6\) in this model"):
        init_modules_from(RaciNet(tiny_config().model), other_path, ("imu_encoder",))
    _, radar_path = _saved(tmp_path, "radar.pt", tiny_config(model={"use_camera": False, "use_imu": False}), 2)
    with pytest.raises(CheckpointError, match=r"radar.pt: the checkpoint has none of \['imu_encoder'\]"):
        init_modules_from(RaciNet(tiny_config().model), radar_path, ("imu_encoder",))
    from hybrid.errors import ConfigError

    with pytest.raises(ConfigError, match=r"train.init_modules: unknown module\(s\) \['lstm'\]"):
        tiny_config(train={"init_modules": ["lstm"]})


def test_training_starts_from_pretrained_encoders(tmp_path, tiny_dataset):
    """The real trainer: radar encoder from one checkpoint, IMU encoder from another; a module
    listed in two checkpoints is refused."""
    radar_model, radar_path = _saved(tmp_path, "radar.pt", tiny_config(model={"use_camera": False, "use_imu": False}), 3)
    imu_model, imu_path = _saved(tmp_path, "imu.pt", tiny_config(model={"use_radar": False, "use_camera": False}), 4)
    cfg = tiny_config(train={"epochs": 1, "lr": 1e-12, "init_from": [str(radar_path), str(imu_path)]})
    result = train(cfg, tiny_dataset, tmp_path / "staged")
    state = load_checkpoint(result.last).model_state
    # lr 1e-12: the trained weights are still the copied ones (to float precision)
    key = next(k for k in state if k.startswith("radar_encoder.") and k.endswith("weight"))
    torch.testing.assert_close(state[key], radar_model.state_dict()[key])
    torch.testing.assert_close(state["imu_encoder.lstm.weight_hh_l0"], imu_model.state_dict()["imu_encoder.lstm.weight_hh_l0"])
    twice = tiny_config(train={"epochs": 1, "init_from": [str(imu_path), str(imu_path)]})
    with pytest.raises(CheckpointError, match=r"imu_encoder is in both .*imu.pt and .*imu.pt"):
        train(twice, tiny_dataset, tmp_path / "twice")


def test_init_from_entry_with_a_module_list(tmp_path, tiny_dataset):
    """PATH:module+module takes only those modules from that checkpoint, so one trained model
    and another run's encoder can start a fine-tune; a listed module the checkpoint lacks, or an
    unknown name, is an error."""
    from hybrid.errors import ConfigError
    from hybrid.train.config import split_init_entry

    assert split_init_entry("runs/a/best.pt") == ("runs/a/best.pt", None)  # train.init_modules apply
    assert split_init_entry("runs/a/best.pt:fusion+pose_head") == ("runs/a/best.pt", ("fusion", "pose_head"))
    assert split_init_entry("C:/runs/best.pt") == ("C:/runs/best.pt", None)  # a drive, not a list
    with pytest.raises(ValueError, match=r"'a.pt:lstm': unknown module\(s\) \['lstm'\]"):
        split_init_entry("a.pt:lstm")
    with pytest.raises(ConfigError, match=r"unknown module\(s\) \['fusoin'\]"):
        tiny_config(train={"init_from": ["a.pt:fusoin"]})

    full_model, full_path = _saved(tmp_path, "full.pt", tiny_config(), seed=5)
    radar_model, radar_path = _saved(tmp_path, "radar.pt", tiny_config(model={"use_camera": False, "use_imu": False}), 6)
    rest = "camera_encoder+imu_encoder+fusion+temporal+pose_head+covariance_head"
    cfg = tiny_config(train={"epochs": 1, "lr": 1e-12,
                             "init_from": [f"{radar_path}:radar_encoder", f"{full_path}:{rest}"]})
    state = load_checkpoint(train(cfg, tiny_dataset, tmp_path / "mixed").last).model_state
    for k, v in state.items():
        if k.endswith("num_batches_tracked"):
            continue
        source = radar_model if k.startswith("radar_encoder.") else full_model
        if k in source.state_dict() and v.is_floating_point():
            torch.testing.assert_close(v, source.state_dict()[k], atol=1e-6, rtol=0, msg=k)
    # the radar-only checkpoint has no camera encoder to give
    bad = tiny_config(train={"epochs": 1, "init_from": [f"{radar_path}:radar_encoder+camera_encoder"]})
    with pytest.raises(CheckpointError, match=r"radar.pt: \['camera_encoder'\] not in both the checkpoint and this model"):
        train(bad, tiny_dataset, tmp_path / "bad")


def test_training_with_the_radar_correspondence_loss(tmp_path, tiny_dataset):
    """train.aux_radar_match_weight adds the correspondence term to the objective (logged per
    epoch); 0 (the paper's objective, the default) leaves it out; negative weights are refused."""
    cfg = tiny_config(train={"epochs": 1, "aux_radar_match_weight": 0.5})
    history = train(cfg, tiny_dataset, tmp_path / "match").history
    assert history[0]["loss"]["radar_match"] > 0
    plain = train(tiny_config(train={"epochs": 1}), tiny_dataset, tmp_path / "plain").history
    assert "radar_match" not in plain[0]["loss"]
    from hybrid.errors import ConfigError

    with pytest.raises(ConfigError, match="train.aux_radar_match_weight must be >= 0, got -1"):
        tiny_config(train={"aux_radar_match_weight": -1})


def test_training_with_the_camera_photometric_loss(tmp_path, tiny_dataset):
    """train.aux_camera_photometric_weight adds the photometric flow term (logged per epoch);
    it is left out by default and without a camera; negative weights are refused."""
    cfg = tiny_config(train={"epochs": 1, "aux_camera_photometric_weight": 0.5})
    history = train(cfg, tiny_dataset, tmp_path / "photo").history
    assert history[0]["loss"]["camera_photo"] > 0
    no_cam = tiny_config(train={"epochs": 1, "aux_camera_photometric_weight": 0.5},
                         model={"use_camera": False})
    assert "camera_photo" not in train(no_cam, tiny_dataset, tmp_path / "nocam").history[0]["loss"]
    from hybrid.errors import ConfigError

    with pytest.raises(ConfigError, match="train.aux_camera_photometric_weight must be >= 0, got -1"):
        tiny_config(train={"aux_camera_photometric_weight": -1})


def test_training_with_the_imu_radar_prior_and_the_inlier_loss(tmp_path, tiny_dataset):
    """model.pose_prior=imu_radar: the trainer stores the calibration's R_pose_body, trains the
    inlier classifier with its loss, and the checkpoint predicts through the prior."""
    import numpy as np

    from hybrid.data.sequence import BoreasSequence, find_sequences

    cfg = tiny_config(model={"pose_prior": "imu_radar", "radar_max_range_m": 30.0},
                      train={"epochs": 1, "lr_warmup_steps": 3, "aux_radar_descriptor_weight": 0.5})
    result = train(cfg, tiny_dataset, tmp_path / "prior")
    assert result.history[0]["loss"]["radar_inlier"] > 0
    assert result.history[0]["loss"]["radar_desc"] > 0  # the target-cell cross-entropy
    ckpt = load_checkpoint(result.last)
    seq = BoreasSequence(find_sequences(tiny_dataset / "train")[0], cfg.data)
    np.testing.assert_allclose(ckpt.model_state["R_pose_body"].numpy(),
                               seq.calib.T_applanix_radar[:3, :3].T, atol=1e-6)
    from hybrid.errors import ConfigError

    bad = tiny_config(model={"pose_prior": "imu_radar"}, data={"pose_frame": "applanix"}, train={"epochs": 1})
    with pytest.raises(ConfigError, match="needs data.pose_frame=radar"):
        train(bad, tiny_dataset, tmp_path / "bad")
    with pytest.raises(ConfigError, match="train.stage"):
        tiny_config(train={"stage": "encoders"})


def test_heads_stage_trains_only_the_blocks_after_the_encoders(tmp_path, tiny_dataset):
    """train.stage=heads: encoders frozen (their weights equal the init checkpoint's), the other
    blocks change, validation runs on the cached drive like the full trainer's."""
    full = train(tiny_config(train={"epochs": 1}), tiny_dataset, tmp_path / "full")
    cache = tmp_path / "enc.pt"
    cfg = tiny_config(model={"pose_prior": "imu"},
                      train={"epochs": 2, "stage": "heads", "lr": 1e-2, "max_windows_per_epoch": 0,
                             "init_from": [str(full.last)], "heads_cache": str(cache),
                             "init_modules": ["radar_encoder", "camera_encoder", "imu_encoder"]})
    result = train(cfg, tiny_dataset, tmp_path / "heads")
    assert len(result.history) == 2 and result.history[0]["val"]["frame_t_rmse_m"] > 0
    # a second run with the same encoders reads the cached encodings (same numbers)
    stamp = cache.stat().st_mtime_ns
    again = train(cfg, tiny_dataset, tmp_path / "heads2")
    assert cache.stat().st_mtime_ns == stamp
    assert again.history[-1]["val"]["frame_t_rmse_m"] == pytest.approx(result.history[-1]["val"]["frame_t_rmse_m"])
    before = load_checkpoint(full.last).model_state
    after = load_checkpoint(result.last).model_state
    for key in before:
        if key.startswith(("radar_encoder.", "camera_encoder.", "imu_encoder.")):
            torch.testing.assert_close(after[key], before[key], atol=0, rtol=0)
    assert not torch.equal(after["temporal.lstm.weight_ih_l0"], before["temporal.lstm.weight_ih_l0"])
    # the cached validation equals the ordinary one on the written checkpoint
    from hybrid.train.validation import validate
    from hybrid.data.sequence import find_sequences

    model = RaciNet(cfg.model)
    load_model_state(model, load_checkpoint(result.last), result.last)
    val = validate(model, cfg, find_sequences(tiny_dataset / "val"), torch.device("cpu"))
    assert val["frame_t_rmse_m"] == pytest.approx(result.history[-1]["val"]["frame_t_rmse_m"], rel=1e-4)


def test_training_under_bf16_autocast_runs_with_finite_losses(tmp_path, tiny_dataset):
    """train.autocast_bf16 (the GPU path; CPU autocast here): one epoch with finite losses."""
    import math

    cfg = tiny_config(model={"pose_prior": "imu_radar"}, train={"epochs": 1, "autocast_bf16": True})
    history = train(cfg, tiny_dataset, tmp_path / "bf16").history
    assert all(math.isfinite(v) for v in history[0]["loss"].values())
    assert history[0]["loss"]["radar_inlier"] > 0
