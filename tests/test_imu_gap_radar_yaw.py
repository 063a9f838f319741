"""An IMU gap under a turn: the radar's own yaw carries the rotation (hybrid/engine/radar_yaw.py).

The drive: tiny sensors on real Boreas motion (80 m from 380 m of boreas-2021-08-05-13-34),
turning by about 100 deg between 4 and 9 s, with no IMU data from 3.5 s to 9.5 s. The front
end: an untrained seeded tiny RaCI-Net with the shipped model's prior (``pose_prior: imu_radar``,
its rotation the integrated gyro's, its translation the scans' correlation at that yaw), so
across the gap nothing but the scans knows the heading.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from hybrid.checkpoint import load_model, save_checkpoint
from hybrid.data.imu import ImuData, ImuFrame, resample_imu
from hybrid.data.sequence import BoreasSequence
from hybrid.engine.radar_yaw import GAP_TILT_SIGMA_RAD, gap_filled_imu, with_radar_yaw
from hybrid.engine.replay import replay_sequence
from hybrid.geometry import rot_x, rot_z, make_pose
from hybrid.sim.faults import parse_fault_specs
from hybrid.sim.writer import simulate_sequence
from network.prior import gyro_rotation_prior
from network.raci_net import RaciNet
from tiny import tiny_config, tiny_sim_config

REPO = Path(__file__).resolve().parents[1]
TRAJ = "boreas-demo:boreas-2021-08-05-13-34:380:90"
GAP_S = (3.5, 9.5)
PRIOR_MODEL = {"pose_prior": "imu_radar", "pose_prior_refine_rotation": False,
               "radar_prior_translation": "correlation", "radar_max_range_m": 30.0,
               "use_camera": False}


@pytest.fixture(scope="module")
def drives(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("gap_yaw")
    return {name: simulate_sequence(root / name, TRAJ, "sunny", 3, tiny_sim_config(),
                                    faults=parse_fault_specs(faults), name=name)
            for name, faults in (("clean", []), ("gap", [f"imu_gap:{GAP_S[0]}:{GAP_S[1]}"]))}


@pytest.fixture(scope="module")
def prior_checkpoint(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    cfg = tiny_config(model=PRIOR_MODEL)
    assert cfg.model.rotation_from_gyro
    return save_checkpoint(tmp_path_factory.mktemp("gap_ckpt") / "prior.pt", config=cfg,
                           model_state=RaciNet(cfg.model).state_dict(), epoch=0,
                           loss_weights=torch.ones(6))


def test_gap_filled_gyro_integrates_to_the_radar_yaw():
    """The gyro that replaces an IMU gap turns the radar by the given yaw about its own z, through
    the network's trapezoid integration; the accelerometer stays the interpolated one."""
    t = np.array([0, 10_000, 260_000, 270_000], dtype=np.int64)  # a 0.25 s hole
    acc = np.array([[0.1, 0.2, 9.8], [0.2, 0.1, 9.8], [0.5, 0.0, 9.7], [0.4, 0.1, 9.8]])
    imu = ImuData(t, np.full((4, 3), 0.3), acc, ImuFrame.APPLANIX, True)
    R_b_r = rot_x(np.pi) @ rot_z(0.02)  # a radar mounted z down, turned a little
    yaw = np.radians(4.0)
    filled = gap_filled_imu(imu, 5_000, 255_000, yaw, R_b_r)
    samples = resample_imu(filled, 5_000, 255_000, 48).astype(np.float32)
    rpy = gyro_rotation_prior(torch.from_numpy(samples)[None, None], torch.tensor([[0.25]]),
                              torch.from_numpy(R_b_r.T.astype(np.float32)))[0, 0].double().numpy()
    np.testing.assert_allclose(rpy, [0.0, 0.0, yaw], atol=1e-6)
    np.testing.assert_allclose(samples[:, :3], resample_imu(imu, 5_000, 255_000, 48)[:, :3], atol=1e-6)


def test_the_output_carries_the_radar_yaw_and_its_sigma():
    """The front end's translation is kept; its rotation becomes the radar's yaw with that yaw's
    sigma, roll and pitch loose, no correlation with the translation."""
    T_b_r = make_pose(rot_x(np.pi), np.array([0.1, 0.3, 1.2]))
    pose = np.array([2.0, 0.1, 0.01, 0.02, -0.01, 0.3])
    cov = np.full((6, 6), 1e-4) + np.eye(6) * 1e-2
    out_pose, out_cov, cam_ok, masks = with_radar_yaw((pose, cov, True, {"m": np.ones(2)}),
                                                      np.radians(5.0), np.radians(0.2), T_b_r, T_b_r)
    np.testing.assert_allclose(out_pose, [2.0, 0.1, 0.01, 0.0, 0.0, np.radians(5.0)], atol=1e-12)
    np.testing.assert_allclose(out_cov[:3, :3], cov[:3, :3])
    np.testing.assert_allclose(out_cov[3:, 3:], np.diag([GAP_TILT_SIGMA_RAD**2, GAP_TILT_SIGMA_RAD**2,
                                                         np.radians(0.2) ** 2]))
    assert not out_cov[:3, 3:].any() and not out_cov[3:, :3].any()
    assert cam_ok and list(masks) == ["m"]


def test_an_imu_gap_frame_measures_the_radar_yaw(drives, prior_checkpoint):
    """Every frame with the IMU gap inside has the radar's own yaw, close to the true yaw, with a
    sane sigma, and enters the graph with its rotation measured; the other frames keep the
    gyro's rotation, unmeasured."""
    model, cfg, _ = load_model(prior_checkpoint)
    seq = BoreasSequence(drives["gap"], cfg.data)
    replay = replay_sequence(seq, model, cfg, np.eye(4))
    net = [e for e in replay.estimates if e.used_radar]
    gap = np.array([e.radar_yaw for e in net])
    assert np.array_equal(gap, [not e.used_imu for e in net]) and 20 <= gap.sum() <= 28
    assert [m.rotation_measured for m in replay.measurements] == list(gap)
    np.testing.assert_array_equal(replay.rel.radar_yaw, gap)
    true_yaw = np.array([f.target[5] for f in replay.rel.frames])
    yaw = np.array([e.rel_pose_radar[5] for e in net])
    err = np.degrees(yaw - true_yaw)[gap]
    sigma = np.degrees(np.sqrt([e.rel_cov_t_rpy_radar[5, 5] for e in net]))[gap]
    assert np.abs(true_yaw[gap]).max() > np.radians(5.0)  # it turns in the gap
    assert np.abs(err).max() < 2.5 and abs(err.mean()) < 0.5, err
    assert np.all((sigma >= 0.03) & (sigma <= 1.0)), sigma
    # outside the gap: the network's own (gyro) rotation
    assert np.abs(np.degrees(yaw - true_yaw)[~gap]).max() < 0.2


def _run_sequence(seq: Path, checkpoint: Path, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "hybrid", "-q", "run-sequence", str(seq),
                           "--checkpoint", str(checkpoint), "--out", str(out)],
                          capture_output=True, text=True, timeout=600, env=env, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads((out / "metrics.json").read_text())


def test_run_sequence_carries_a_6_s_imu_gap_through_a_turn(drives, prior_checkpoint, tmp_path):
    """``hybrid run-sequence`` on the drive with the gap: open-loop and smoothed ATE within 1.5x of
    the same drive without it (both about 1 m; 7.6 m and 8.7 m with the interpolated gyro)."""
    clean = _run_sequence(drives["clean"], prior_checkpoint, tmp_path / "clean")
    gap = _run_sequence(drives["gap"], prior_checkpoint, tmp_path / "gap")
    for name in ("open_loop", "smoothed"):
        assert gap[name]["ate_m"] <= 1.5 * clean[name]["ate_m"], (name, gap[name]["ate_m"],
                                                                  clean[name]["ate_m"])
