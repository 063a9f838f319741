"""The estimation engine: offline replay == streaming, the batched network path == the engine's
step, batch/incremental smoothing of the same measurements, ground truth optional, the first pose.

One tiny simulated drive with every fault at once (camera blackout, two dropped radar scans, an
IMU gap: ``hybrid simulate --fault ...``), an untrained seeded RaCI-Net, GTSAM ISAM2.
"""
from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from graphs.types import GnssFix
from hybrid.checkpoint import load_model, save_checkpoint
from hybrid.cli import main
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import ConfigError, DataError
from hybrid.engine.estimator import Estimator, EstimatorOptions
from hybrid.geometry import inverse, so3_log
from hybrid.pipeline.evaluate import evaluate
from hybrid.engine.inference import predict_sequence
from hybrid.engine.initial_pose import initial_pose, parse_pose, pose_from_gnss
from hybrid.engine.replay import estimate_sequence
from hybrid.sources.boreas import BoreasSource
from hybrid.evaluation import smooth
from hybrid.sim.faults import parse_fault_specs
from hybrid.sim.writer import simulate_sequence
from hybrid.trajectory import read_boreas_odometry
from network.raci_net import RaciNet
from tiny import tiny_config, tiny_sim_config

POS_TOL_M = 1e-6  # the acceptance bound of streaming vs offline
ROT_TOL_RAD = 1e-8
FAULTS = ["camera_blackout:3.0:5.0:missing", "radar_drop:2", "imu_gap:9.0:9.3"]
GT_FILES = ("radar_poses.csv", "camera_poses.csv", "lidar_poses.csv", "gps_post_process.csv")


@pytest.fixture(scope="module")
def fault_seq(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("engine_sim")
    return simulate_sequence(root, "procedural:80", "sunny", 7, tiny_sim_config(),
                             faults=parse_fault_specs(FAULTS), name="faults")


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = tiny_config()
    return save_checkpoint(tmp_path_factory.mktemp("engine_ckpt") / "tiny.pt", config=cfg,
                           model_state=RaciNet(cfg.model).state_dict(), epoch=0,
                           loss_weights=torch.zeros(6))


@pytest.fixture(scope="module")
def loaded(checkpoint):
    model, cfg, _ = load_model(checkpoint)
    return model, cfg


@pytest.fixture(scope="module")
def offline(fault_seq, loaded):
    """``run-sequence --mode incremental``'s estimate of the fault drive."""
    model, cfg = loaded
    seq = BoreasSequence(fault_seq, cfg.data)
    return estimate_sequence(seq, model, cfg, mode="incremental")


def _errors(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    dp = float(np.max(np.linalg.norm(T_a[:, :3, 3] - T_b[:, :3, 3], axis=1)))
    dr = max(float(np.linalg.norm(so3_log(a[:3, :3].T @ b[:3, :3]))) for a, b in zip(T_a, T_b))
    return dp, dr


def test_the_fault_drive_has_every_fault(fault_seq, offline):
    est = offline.replay.estimates
    assert sum(e.imu_only for e in est) == 2  # two dropped scans: two IMU-only intervals
    assert any(e.used_radar and not e.used_imu for e in est)  # the IMU gap, bridged
    net = [e for e in est if e.used_radar]
    assert 3 <= sum(not e.used_camera for e in net) < len(net) - 10  # the blackout


def test_offline_incremental_equals_streaming(fault_seq, loaded, offline):
    """A live stream, with camera images arriving 60 ms and radar scans 20 ms after their stamps
    (the IMU is the clock; the estimator told to wait 0.1 s for late images), gives
    run-sequence --mode incremental's poses and covariances."""
    model, cfg = loaded
    seq = BoreasSequence(fault_seq, cfg.data)
    imu = seq.imu_body()
    arrival = {0: 0, 2: 20_000, 3: 60_000}
    msgs = sorted(BoreasSource(seq).order(), key=lambda m: (m[0] + arrival[m[1]], m[1]))
    est = Estimator(None, seq.calib, np.eye(4), model=model, config=cfg,
                    options=EstimatorOptions(camera_latency_s=0.1))
    live = []
    for t, kind, k in msgs:
        if kind == 0:
            live += est.push_imu(t, imu.omega[k], imu.acc[k])
        elif kind == 2:
            live += est.push_radar(t, seq.load_radar(k))
        else:
            live += est.push_camera(t, seq.load_camera(k))
    live += est.flush()
    ref = offline.runs["smoothed"].result
    res = est.result()
    np.testing.assert_array_equal(res.t_us, ref.t_us)
    dp, dr = _errors(res.T_w_b, ref.T_w_b)
    assert dp <= POS_TOL_M and dr <= ROT_TOL_RAD, (dp, dr)
    np.testing.assert_allclose(res.cov_rot_trans, ref.cov_rot_trans, rtol=0, atol=1e-12)
    # the filtered estimates too, state by state, with the same flags
    off = offline.replay.estimates
    assert [e.t_us for e in live] == [e.t_us for e in off]
    assert [(e.used_radar, e.used_camera, e.used_imu) for e in live] == \
        [(e.used_radar, e.used_camera, e.used_imu) for e in off]
    dp, dr = _errors(np.stack([e.T_w_b for e in live]), np.stack([e.T_w_b for e in off]))
    assert dp <= POS_TOL_M and dr <= ROT_TOL_RAD, (dp, dr)


def test_batched_network_path_equals_the_engine_step(fault_seq, loaded, offline):
    """predict_sequence (windows of frames, training validation) computes the engine's step."""
    model, cfg = loaded
    seq = BoreasSequence(fault_seq, cfg.data)
    pred = predict_sequence(model, seq, cfg.data, "cpu", chunk=8)
    rp = offline.replay.rel
    assert [(f.t0_us, f.t1_us) for f in pred.frames] == [(f.t0_us, f.t1_us) for f in rp.frames]
    np.testing.assert_array_equal(pred.flags, rp.flags)
    np.testing.assert_allclose(pred.pose, rp.pose, atol=1e-5)
    np.testing.assert_allclose(pred.cov, rp.cov, rtol=1e-4, atol=1e-9)


def test_smoothing_the_engine_measurements_gives_the_engine_graph(fault_seq, loaded, offline):
    """smooth(mode="incremental") over the replay's measurements (how evaluate smooths cached
    network outputs and baselines) is the engine's own ISAM2."""
    model, cfg = loaded
    seq = BoreasSequence(fault_seq, cfg.data)
    rel = offline.replay.rel
    again = smooth(seq, rel, cfg.data, cfg.graph, "incremental")
    # smooth() moves its result into the ground truth's world: undo that rigid move
    T_b_r = seq.calib.T_applanix_radar
    A = again.ground_truth.T_world_sensor[0] @ inverse(T_b_r)
    ref = offline.runs["smoothed"].result
    dp, dr = _errors(inverse(A) @ again.smoothed_result.T_w_b, ref.T_w_b)
    assert dp < 1e-6 and dr < 1e-8, (dp, dr)
    np.testing.assert_allclose(again.smoothed_result.cov_rot_trans, ref.cov_rot_trans, rtol=1e-6,
                               atol=1e-12)


def test_estimate_does_not_depend_on_ground_truth(fault_seq, loaded, offline, tmp_path):
    """The same drive with every ground-truth file removed: the same trajectory (the engine never
    reads ground truth; the first pose is the identity either way)."""
    model, cfg = loaded
    bare = tmp_path / "bare"
    shutil.copytree(fault_seq, bare)
    for name in GT_FILES:
        (bare / "applanix" / name).unlink(missing_ok=True)
    seq = BoreasSequence(bare, cfg.data)
    est = estimate_sequence(seq, model, cfg, mode="incremental")
    a, b = est.runs["smoothed"].result, offline.runs["smoothed"].result
    np.testing.assert_array_equal(a.t_us, b.t_us)
    np.testing.assert_array_equal(a.T_w_b, b.T_w_b)
    assert all(not f.has_target for f in est.replay.rel.frames)


def test_run_sequence_without_ground_truth_writes_trajectories(fault_seq, checkpoint, tmp_path, capsys):
    bare = tmp_path / "bare"
    shutil.copytree(fault_seq, bare)
    for name in GT_FILES:
        (bare / "applanix" / name).unlink(missing_ok=True)
    out = tmp_path / "out"
    rc = main(["run-sequence", str(bare), "--checkpoint", str(checkpoint), "--out", str(out),
               "--mode", "incremental"])
    assert rc == 0
    assert "no error can be computed" in capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["ground_truth"] is False and "no error can be computed" in metrics["smoothed"]["error"]
    n_states = len(BoreasSequence(bare).radar_stamps_us)
    for name in ("open_loop", "smoothed"):
        traj = read_boreas_odometry(out / "trajectories" / f"{name}_radar.txt")
        assert len(traj) == n_states and np.all(np.isfinite(traj.T_world_sensor))
    # the first body pose is the identity in position and heading (the gauge); its roll and
    # pitch are the graph's (gravity observes them, graph.prior_tilt_sigma_rad)
    first_radar = read_boreas_odometry(out / "trajectories" / "smoothed_radar.txt").T_world_sensor[0]
    first = first_radar @ np.linalg.inv(BoreasSequence(bare).calib.T_applanix_radar)
    np.testing.assert_allclose(first[:3, 3], 0.0, atol=1e-3)
    assert abs(np.arctan2(first[1, 0], first[0, 0])) < 1e-3
    assert (out / "config.yaml").read_text().count("graph:") == 1
    assert main(["inspect", str(bare)]) == 0


def test_evaluate_without_ground_truth_runs(fault_seq, checkpoint, tmp_path):
    data = tmp_path / "data"
    bare = data / "bare"
    shutil.copytree(fault_seq, bare)
    for name in GT_FILES:
        (bare / "applanix" / name).unlink(missing_ok=True)
    # incremental: batch LM marginals over this drive's IMU gap fail in GTSAM (on main too)
    evaluate([checkpoint, "baseline:radar-icp"], data, tmp_path / "ev", use_gnss=True, plots=True,
             mode="incremental")
    results = json.loads((tmp_path / "ev" / "results.json").read_text())
    rows = [r for model in results.values() for r in model["sequences"]]
    assert len(rows) == 2 and all(r["ground_truth"] is False for r in rows)
    assert list((tmp_path / "ev" / "plots").glob("*/bare_trajectories.png"))
    config = (tmp_path / "ev" / "config.yaml").read_text()
    assert config.startswith("# graph settings shared by every model, from ")


# ------------------------------------------------------------------------------- first pose


def test_initial_pose_from_twelve_numbers_and_its_errors():
    T = np.eye(4)
    T[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [1.0, 2.0, 3.0]
    text = ",".join(f"{v:g}" for v in T[:3].ravel())
    np.testing.assert_array_equal(parse_pose(text), T)
    np.testing.assert_array_equal(initial_pose(text.replace(",", " ")), T)
    np.testing.assert_array_equal(initial_pose(None), np.eye(4))
    with pytest.raises(ConfigError, match="12 finite numbers"):
        parse_pose("1,0,0,0")
    with pytest.raises(ConfigError, match="expected 12 numbers"):
        parse_pose("a" * 3)
    with pytest.raises(ConfigError, match="not a rotation"):
        parse_pose("2,0,0,0,0,1,0,0,0,0,1,0")


def test_initial_pose_from_gnss_heads_along_the_track():
    sig = np.full(3, 0.5)
    # driving north-west (135 deg from east), antenna 1 m forward of the body origin
    d = np.array([-1.0, 1.0, 0.0]) / np.sqrt(2)
    fixes = [GnssFix(k * 1_000_000, np.array([100.0, 50.0, 3.0]) + 8.0 * k * d, sig) for k in range(5)]
    T = pose_from_gnss(fixes, lever_arm_b_m=(0.0, 1.0, 0.0))
    np.testing.assert_allclose(T[:3, 1], d, atol=1e-12)  # body y (forward) along the track
    np.testing.assert_allclose(T[:3, 2], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], fixes[0].pos_enu - d, atol=1e-12)
    with pytest.raises(DataError, match="no GNSS fixes"):
        pose_from_gnss([])
    with pytest.raises(DataError, match="never moves"):
        pose_from_gnss(fixes[:2])


def test_bad_initial_pose_is_one_line_exit_2(fault_seq, checkpoint, tmp_path, capsys):
    rc = main(["run-sequence", str(fault_seq), "--checkpoint", str(checkpoint), "--out",
               str(tmp_path / "o"), "--initial-pose", "1,2,3"])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--initial-pose" in err[0]


def test_an_unreadable_radar_scan_is_a_dropped_scan(fault_seq, loaded, offline, tmp_path, caplog):
    model, cfg = loaded
    copy = tmp_path / "corrupt"
    shutil.copytree(fault_seq, copy)
    seq = BoreasSequence(copy, cfg.data)
    path = seq.radar_path(20)
    path.write_bytes(path.read_bytes()[:40])  # truncated PNG
    with caplog.at_level("WARNING", logger="hybrid"):
        rp = estimate_sequence(seq, model, cfg, mode="incremental").replay
    assert any("radar scan 20 unusable" in r.getMessage() for r in caplog.records)
    t20 = int(seq.radar_stamps_us[20])
    assert t20 not in [e.t_us for e in rp.estimates]
    after = [e for e in rp.estimates if e.t_us > t20][0]  # the interval over the lost scan
    assert after.imu_only and np.all(np.isfinite(after.T_w_b))
    assert sum(e.imu_only for e in rp.estimates) == sum(e.imu_only for e in offline.replay.estimates) + 1


def test_networks_and_baselines_share_the_checkpoints_graph(tmp_path, caplog):
    """One evaluate run, one graph: the baseline runs with the network checkpoint's recommended
    graph settings, and the log names the fields that differ from its own."""
    import dataclasses

    from hybrid.pipeline.evaluated_model import EvaluatedModel, shared_graph

    cfg = tiny_config()
    cfg = dataclasses.replace(cfg, graph=dataclasses.replace(cfg.graph, learned_cov_scale=7.0))
    ckpt = save_checkpoint(tmp_path / "net.pt", config=cfg, model_state=RaciNet(cfg.model).state_dict(),
                           epoch=0, loss_weights=torch.zeros(6))
    models = [EvaluatedModel("baseline:radar-icp", (), None, "cpu"), EvaluatedModel(str(ckpt), (), None, "cpu")]
    assert models[0].cfg.graph.learned_cov_scale != 7.0  # the packaged default
    with caplog.at_level("WARNING", logger="hybrid"):
        graph, source = shared_graph(models)
    assert source == str(ckpt) and graph.learned_cov_scale == 7.0
    assert all(m.cfg.graph == graph for m in models)
    line = [r.getMessage() for r in caplog.records if "graph settings differ" in r.getMessage()]
    assert len(line) == 1 and "baseline:radar-icp" in line[0] and "learned_cov_scale" in line[0]
    # --set wins over the checkpoint for every model
    models = [EvaluatedModel(str(ckpt), ("graph.learned_cov_scale=2",), None, "cpu"),
              EvaluatedModel("baseline:radar-icp", ("graph.learned_cov_scale=2",), None, "cpu")]
    assert shared_graph(models)[0].learned_cov_scale == 2.0


def test_gnss_replay_reusing_the_network_outputs_equals_running_it(fault_seq, loaded, offline):
    """The incremental GNSS run replays the drive with the first pass's network outputs; a
    replay that runs the network again gives the same poses and covariances."""
    from hybrid.engine.replay import replay_sequence
    from hybrid.engine.smoothing import GnssOptions, gnss_fixes

    model, cfg = loaded
    seq = BoreasSequence(fault_seq, cfg.data)
    fixes = gnss_fixes(seq, GnssOptions())
    T_w_b0 = pose_from_gnss(fixes)
    reused = replay_sequence(seq, model, cfg, T_w_b0, gnss_fixes=fixes,
                             network_outputs=offline.replay.rel).smoothed()
    rerun = replay_sequence(seq, model, cfg, T_w_b0, gnss_fixes=fixes).smoothed()
    dp, dr = _errors(reused.T_w_b, rerun.T_w_b)
    assert dp <= POS_TOL_M and dr <= ROT_TOL_RAD
    np.testing.assert_allclose(reused.cov_rot_trans, rerun.cov_rot_trans, rtol=1e-9, atol=1e-12)
    with pytest.raises(RuntimeError, match="no recorded front-end output"):
        replay_sequence(seq, model, cfg, T_w_b0, network_outputs=dataclasses.replace(
            offline.replay.rel, frames=offline.replay.rel.frames[:-1], pose=offline.replay.rel.pose[:-1]))
