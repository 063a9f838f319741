"""run-sequence / evaluate end to end on tiny simulated sequences, and the graph with a
perturbed-ground-truth source (known, correct covariances)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from graphs.config import GraphConfig
from graphs.types import RelativePoseMeasurement
from hybrid.cli import main
from hybrid.data.frames import build_frames
from hybrid.data.sequence import BoreasSequence
from hybrid.pipeline.evaluate import evaluate
from hybrid.metrics import evaluate_trajectory
from hybrid.consistency import pose_consistency, relative_pose_consistency
from hybrid.engine.smoothing import GnssOptions
from hybrid.evaluation import smooth
from hybrid.engine.sources import perturbed_ground_truth
from hybrid.geometry import inverse, make_pose
from hybrid.trajectory import read_boreas_odometry, read_frame, read_tum
from tiny import tiny_config


def test_run_sequence_cli_smoke(tiny_dataset, tiny_checkpoint, tmp_path, capsys):
    seq = next((tiny_dataset / "val").iterdir())
    out = tmp_path / "run"
    rc = main(["run-sequence", str(seq), "--checkpoint", str(tiny_checkpoint), "--out", str(out),
               "--gnss", "--json"])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    metrics = json.loads((out / "metrics.json").read_text())
    assert printed == metrics
    for name in ("open_loop", "smoothed", "smoothed_gnss"):
        for key in ("kitti_2d", "kitti_3d", "t_err_pct", "r_err_deg_per_100m", "ate_m", "per_length"):
            assert key in metrics[name]
        assert np.isfinite(metrics[name]["ate_m"])
    assert np.isfinite(metrics["smoothed"]["nees"])
    # the open-loop row carries the per-frame NEES of the network's own covariances
    assert metrics["open_loop"]["nees"] > 0 and 0 <= metrics["open_loop"]["cov_1sigma"] <= 1
    n_states = metrics["frames"] + 1
    traj = out / "trajectories"
    for name in ("open_loop", "smoothed", "smoothed_gnss"):
        assert len(read_boreas_odometry(traj / f"{name}_radar.txt")) == n_states
        assert len(read_tum(traj / f"{name}_radar.tum")) == n_states
        # the ground truth beside every prediction: same stamps, same frame
        for sub, frame in (("", "radar"), ("kitti_2d/", "radar"), ("kitti_3d/", "applanix")):
            pred, gt = read_tum(traj / f"{sub}{name}_{frame}.tum"), read_tum(traj / f"{sub}gt/{name}_{frame}.tum")
            assert np.array_equal(pred.t_us, gt.t_us)
            assert read_frame(traj / f"{sub}{name}_{frame}.tum") == read_frame(traj / f"{sub}gt/{name}_{frame}.tum") == frame
        for key, n_gt in (("kitti_2d", n_states), ("kitti_3d", None)):
            assert metrics[name][key]["t_err_pct"] is None  # a 40 m drive has no 100 m segment
            assert n_gt is None or metrics[name][key]["n_poses"] == n_gt
    cov_lines = (out / "trajectories" / "smoothed_cov.csv").read_text().splitlines()
    assert cov_lines[0].startswith("t_us,c_rot_x_rot_x") and len(cov_lines) == n_states + 1
    for png in ("trajectories", "segment_errors", "attention_masks", "covariance_ellipses"):
        assert (out / "plots" / f"{png}.png").stat().st_size > 1000


def test_run_sequence_incremental_table(tiny_dataset, tiny_checkpoint, tmp_path, capsys):
    seq = next((tiny_dataset / "test").iterdir())  # has a camera blackout and a dropped scan
    rc = main(["run-sequence", str(seq), "--checkpoint", str(tiny_checkpoint), "--out",
               str(tmp_path / "inc"), "--mode", "incremental"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "open_loop" in out and "smoothed" in out
    m = json.loads((tmp_path / "inc" / "metrics.json").read_text())
    assert m["mode"] == "incremental" and np.isfinite(m["smoothed"]["ate_m"])


@pytest.mark.parametrize("args, needle", [
    (["--checkpoint", "{tmp}/missing.pt"], "checkpoint not found"),
    (["--checkpoint", "{ckpt}", "{tmp}/no-such-sequence"], "no-such-sequence"),
])
def test_run_sequence_bad_input_one_line_exit_2(args, needle, tmp_path, tiny_checkpoint, capsys):
    args = [a.format(tmp=tmp_path, ckpt=tiny_checkpoint) for a in args]
    rc = main(["run-sequence", *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_perturbed_ground_truth_smoothing_beats_open_loop(long_tiny_sequence):
    """Correct covariances: smoothing with IMU must beat open loop, and NEES ~ 6."""
    cfg = tiny_config()
    seq = BoreasSequence(long_tiny_sequence, cfg.data)
    frames = build_frames(seq, cfg.data)
    sig = np.array([0.05, 0.05, 0.05, np.radians(0.3), np.radians(0.3), np.radians(0.3)])
    open_t, smooth_t, nees = [], [], []
    for seed in range(3):
        rel = perturbed_ground_truth(frames, sig, seed=seed)
        out = smooth(seq, rel, cfg.data, GraphConfig(), "batch")
        gt_body = out.ground_truth.T_world_sensor @ inverse(seq.calib.T_applanix_radar)
        for acc, traj in ((open_t, out.open_loop), (smooth_t, out.smoothed)):
            res = evaluate_trajectory("x", traj, seq.root, seq.calib.T_applanix_radar)
            acc.append(res.kitti("2d").t_err_pct)
        nees.append(pose_consistency(out.smoothed_result, gt_body)["nees"])
    assert np.mean(smooth_t) < np.mean(open_t), (open_t, smooth_t)
    assert 0.5 * 6 <= np.mean(nees) <= 2.0 * 6, nees


def test_relative_pose_consistency_known_answers(long_tiny_sequence):
    """Per-frame NEES of a calibrated source is the dimension, and follows the graph's scale."""
    cfg = tiny_config()
    seq = BoreasSequence(long_tiny_sequence, cfg.data)
    frames = build_frames(seq, cfg.data) * 20  # more frames: a tighter chi-square mean
    sig = np.array([0.05, 0.05, 0.05, np.radians(0.3), np.radians(0.3), np.radians(0.3)])
    rel = perturbed_ground_truth(frames, sig, seed=4)
    n = len(frames)
    calibrated = relative_pose_consistency(rel, GraphConfig())
    tol = 4 * np.sqrt(2 * 6 / n) * 6  # 4 sigma of the mean of n chi-square(6) draws
    assert abs(calibrated["nees"] - 6.0) < tol, calibrated
    assert abs(calibrated["cov_1sigma"] - 0.683) < 0.03 and abs(calibrated["cov_2sigma"] - 0.954) < 0.02
    # the graph's covariance scale enters: 4x the covariance -> a quarter of the NEES
    scaled = relative_pose_consistency(rel, GraphConfig(learned_cov_scale=4.0))
    assert scaled["nees"] == pytest.approx(calibrated["nees"] / 4.0, rel=1e-9)
    assert scaled["cov_1sigma"] > 0.9
    # a floor on the translation sigmas far above the noise: NEES falls to ~3 (rotation only)
    floored = relative_pose_consistency(rel, GraphConfig(learned_sigma_floor_trans_m=5.0))
    assert abs(floored["nees"] - 3.0) < tol
    # an angle error across ±π is wrapped, not counted as 2π
    wrapped = perturbed_ground_truth(frames[:1], sig, seed=0)
    pose = wrapped.pose.copy()
    pose[0, 5] = frames[0].target[5] + 2 * np.pi
    pose[0, :5] = frames[0].target[:5]
    one = relative_pose_consistency(type(wrapped)(frames=frames[:1], pose=pose, cov=wrapped.cov,
                                                  masks={}), GraphConfig())
    assert one["nees"] < 1e-12


def test_frame_error_autocorrelation_recovers_a_gauss_markov_error(long_tiny_sequence):
    """Frame errors from a white + Gauss-Markov process of known (c, tau): the measured
    autocorrelation follows c phi^lag and the fit returns (c, tau); independent errors give ~0."""
    import dataclasses

    from hybrid.consistency import fit_correlated_errors, frame_error_autocorrelation
    from hybrid.engine.sources import RelativePoses

    cfg = tiny_config()
    frames = build_frames(BoreasSequence(long_tiny_sequence, cfg.data), cfg.data)
    frames = [dataclasses.replace(f, follows_gap=False) for f in frames * 80]
    n, dt_s = len(frames), 0.25
    c, tau = 0.8, 2.0
    phi = np.exp(-dt_s / tau)
    sig = np.array([0.05, 0.05, 0.05, np.radians(0.3), np.radians(0.3), np.radians(0.3)])
    rng = np.random.default_rng(3)
    gm = np.zeros((n, 6))
    gm[0] = rng.normal(0, 1, 6)
    for k in range(1, n):
        gm[k] = phi * gm[k - 1] + np.sqrt(1 - phi**2) * rng.normal(0, 1, 6)
    u = np.sqrt(c) * gm + np.sqrt(1 - c) * rng.normal(0, 1, (n, 6))
    target = np.stack([f.target for f in frames])
    cov = np.broadcast_to(np.diag(sig**2), (n, 6, 6)).copy()
    rel = RelativePoses(frames=frames, pose=target + u * sig, cov=cov, masks={})
    acf = frame_error_autocorrelation(rel, GraphConfig())
    np.testing.assert_allclose(acf[[0, 3, 15]], c * phi ** np.array([1, 4, 16]), atol=0.08)
    c_fit, tau_fit = fit_correlated_errors(acf, dt_s)
    assert abs(c_fit - c) < 0.1 and abs(tau_fit - tau) < 0.6, (c_fit, tau_fit)
    white = RelativePoses(frames=frames, pose=target + rng.normal(0, 1, (n, 6)) * sig, cov=cov, masks={})
    assert np.max(np.abs(frame_error_autocorrelation(white, GraphConfig())[:10])) < 0.05
    assert fit_correlated_errors(-np.ones(5), dt_s) == (0.0, pytest.approx(np.nan, nan_ok=True))


def test_frame_error_autocorrelation_stops_at_gaps(long_tiny_sequence):
    """Pairs are taken within runs of consecutive frames only: runs of two frames with
    alternating error signs are fully correlated inside a run and anti-correlated across."""
    import dataclasses

    from hybrid.consistency import frame_error_autocorrelation
    from hybrid.engine.sources import RelativePoses

    cfg = tiny_config()
    base = build_frames(BoreasSequence(long_tiny_sequence, cfg.data), cfg.data)
    frames = [dataclasses.replace(base[k % len(base)], follows_gap=(k % 2 == 0)) for k in range(40)]
    sign = np.where((np.arange(40) // 2) % 2 == 0, 1.0, -1.0)
    target = np.stack([f.target for f in frames])
    cov = np.broadcast_to(np.eye(6) * 0.01, (40, 6, 6)).copy()
    rel = RelativePoses(frames=frames, pose=target + 0.1 * sign[:, None], cov=cov, masks={})
    acf = frame_error_autocorrelation(rel, GraphConfig(), max_lag=3)
    assert acf[0] == pytest.approx(0.5)  # 20 in-run pairs of +1 over 40 frames of energy 1
    assert np.isnan(acf[1]) and np.isnan(acf[2])  # no run is longer than two frames
    joined = RelativePoses(frames=[dataclasses.replace(f, follows_gap=False) for f in frames],
                           pose=rel.pose, cov=cov, masks={})
    assert abs(frame_error_autocorrelation(joined, GraphConfig(), max_lag=1)[0]) < 0.05


def test_initial_velocity_prior_is_as_uncertain_as_the_first_relative_pose():
    """sigma_v = sqrt(sigma_t,max^2 / dt^2 + prior_vel_sigma^2) from the covariance the graph
    uses for the first frame, capped at MAX_INITIAL_VEL_SIGMA_MPS."""
    from hybrid.engine.smoothing import MAX_INITIAL_VEL_SIGMA_MPS, initial_state

    def first(sigma_t):
        cov = np.diag(np.r_[np.full(3, 1e-4), np.array([0.05, sigma_t, 0.05]) ** 2])
        return RelativePoseMeasurement(0, 250_000, make_pose(np.eye(3), [0.0, 2.0, 0.0]), cov)

    init = initial_state(0, np.eye(4), first(0.1), GraphConfig())
    np.testing.assert_allclose(init.vel_w, [0.0, 8.0, 0.0])
    assert init.vel_sigma_mps == pytest.approx(np.hypot(0.1 / 0.25, 0.1))
    scaled = initial_state(0, np.eye(4), first(0.1), GraphConfig(learned_cov_scale=4.0))
    assert scaled.vel_sigma_mps == pytest.approx(np.hypot(0.2 / 0.25, 0.1))
    assert initial_state(0, np.eye(4), first(1.0), GraphConfig()).vel_sigma_mps == MAX_INITIAL_VEL_SIGMA_MPS


def test_a_wrong_first_frame_does_not_set_the_speed_of_the_drive(long_tiny_sequence):
    """The first relative pose 1 m (4 m/s) too long, with a covariance that says so: the
    smoothed first velocity stays within 1 m/s of the truth (a fixed 0.1 m/s prior on the
    first frame's velocity, whatever the relative pose's covariance, keeps it 1.4 m/s off here,
    and 5 m/s off on the embedded default drive, whose speed it then bends for the whole
    drive)."""
    cfg = tiny_config()
    seq = BoreasSequence(long_tiny_sequence, cfg.data)
    frames = build_frames(seq, cfg.data)
    sig = np.array([0.05, 0.05, 0.05, np.radians(0.3), np.radians(0.3), np.radians(0.3)])
    rel = perturbed_ground_truth(frames, sig, seed=5)
    rel.pose[0, 0] += 1.0  # network x = radar forward
    rel.cov[0, 0, 0] = 1.0
    out = smooth(seq, rel, cfg.data, GraphConfig(), "batch")
    v_true = seq.poses("applanix").vel_enu[np.searchsorted(seq.poses("applanix").t_us, out.smoothed_result.t_us[0])]
    v0 = out.smoothed_result.vel_w[0]
    assert np.linalg.norm(v0 - v_true) < 1.0, (v0, v_true)


def test_gnss_pulls_trajectory_within_noise(long_tiny_sequence):
    cfg = tiny_config()
    seq = BoreasSequence(long_tiny_sequence, cfg.data)
    frames = build_frames(seq, cfg.data)
    # A strongly drifting source (biased yaw) with honest-looking covariances.
    rel = perturbed_ground_truth(frames, np.array([0.2, 0.2, 0.2, 0.01, 0.01, 0.01]), seed=1)
    rel.pose[:, 5] += np.radians(1.0)
    out = smooth(seq, rel, cfg.data, GraphConfig(), "batch",
                 gnss=GnssOptions(derive=True, rate_hz=1.0, sigma_m=1.5, seed=2))
    err = np.linalg.norm(out.smoothed.positions - out.ground_truth.positions, axis=1)
    err_open = np.linalg.norm(out.open_loop.positions - out.ground_truth.positions, axis=1)
    # within the fixes' noise (sigma 1.5 m; the GNSS run also starts from a noisy fix)
    assert np.sqrt(np.mean(err**2)) <= 1.1 * 1.5
    assert np.sqrt(np.mean(err_open**2)) > 3.0


def test_batch_started_from_incremental_pass_escapes_the_open_loop_minimum(long_tiny_sequence):
    """A source that turns 5 deg too far every frame, claiming 0.6 deg: LM started from its open
    loop (spinning in circles) stops in a wrong minimum against GNSS; started from an ISAM2 pass
    it does not. Where the open loop is near the truth both starts reach the same optimum."""
    cfg = tiny_config()
    seq = BoreasSequence(long_tiny_sequence, cfg.data)
    frames = build_frames(seq, cfg.data)
    rmse = {}
    for yaw_bias_deg in (1.0, 5.0):
        rel = perturbed_ground_truth(frames, np.array([0.2, 0.2, 0.2, 0.01, 0.01, 0.01]), seed=1)
        rel.pose[:, 5] += np.radians(yaw_bias_deg)
        for init, lag_s in (("composed", 0.0), ("incremental", 0.0), ("incremental", 5.0)):
            # GNSS gate off: it trusts the predicted covariance, and this source claims 0.6 deg
            # for 5 deg errors, so the gate would reject good fixes (what this test is not about)
            graph = GraphConfig(batch_init=init, batch_init_lag_s=lag_s, gnss_gate_chi2=0.0)
            out = smooth(seq, rel, cfg.data, graph,
                         "batch", gnss=GnssOptions(derive=True, rate_hz=1.0, sigma_m=1.5, seed=2))
            err = np.linalg.norm(out.smoothed.positions - out.ground_truth.positions, axis=1)
            rmse[yaw_bias_deg, init, lag_s] = float(np.sqrt(np.mean(err**2)))
    assert rmse[1.0, "incremental", 0.0] == pytest.approx(rmse[1.0, "composed", 0.0], abs=0.01)
    assert rmse[5.0, "composed", 0.0] > 20.0, rmse
    # a windowed (fixed-lag) pass is a start as good as the full one here (with GNSS)
    for lag_s in (0.0, 5.0):
        assert rmse[5.0, "incremental", lag_s] < 0.3 * rmse[5.0, "composed", 0.0], rmse


def test_evaluate_tables(tiny_dataset, tiny_checkpoint, tmp_path):
    md = evaluate([tiny_checkpoint, "baseline:radar-icp", "baseline:imu"], tiny_dataset, tmp_path / "ev",
                  split="val", use_gnss=True)
    assert "## Per weather" in md and "radar-icp" in md and "night" in md
    for f in ("results.md", "results.json", "per_sequence.csv", "per_length.csv",
              "per_weather.csv", "summary.csv"):
        assert (tmp_path / "ev" / f).is_file()
    res = json.loads((tmp_path / "ev" / "results.json").read_text())
    assert set(res) == {tiny_checkpoint.parent.name, "radar-icp", "imu"}
    seq_name = res["radar-icp"]["sequences"][0]["sequence"]
    net_plots = tmp_path / "ev" / "plots" / tiny_checkpoint.parent.name
    assert (net_plots / f"{seq_name}_masks.png").is_file()
    assert (net_plots / f"{seq_name}_trajectories.png").is_file()
    # every model's trajectories, with the ground truth beside each (same stamps and frame)
    for model, names in ((tiny_checkpoint.parent.name, ("open_loop", "smoothed", "smoothed_gnss")),
                         ("radar-icp", ("open_loop", "smoothed")), ("imu", ("open_loop",))):
        folder = tmp_path / "ev" / "trajectories" / model / seq_name
        for name in names:
            for sub, frame in (("", "radar"), ("kitti_2d/", "radar"), ("kitti_3d/", "applanix")):
                pred = read_tum(folder / f"{sub}{name}_{frame}.tum")
                assert np.array_equal(pred.t_us, read_tum(folder / f"{sub}gt/{name}_{frame}.tum").t_us)
    icp = res["radar-icp"]["aggregate"]["smoothed"]
    assert set(icp["kitti_3d"]) == {"t_err_pct", "r_err_deg_per_100m"}
    assert icp["ate_m"] is not None and icp["ate_m"] < 5.0
    # per-frame NEES of the ICP's sigmas fitted on the validation split: near the dimension (6),
    # not the 0.04 of the earlier 0.3 m / 0.5 deg
    icp_frames = res["radar-icp"]["aggregate"]["open_loop"]
    assert 1.5 < icp_frames["nees"] < 24 and icp_frames["cov_2sigma"] > 0.6, icp_frames
    # and how correlated its frame errors are, with the Gauss-Markov fit, in JSON and Markdown
    corr = icp_frames["error_correlation"]
    assert len(corr["acf"]) == 40 and corr["frame_dt_s"] == pytest.approx(0.25, abs=0.01)
    assert 0.0 <= corr["fit_correlation"] < 1.0
    assert "## Frame-error correlation (open loop)" in md and "fit tau [s]" in md
    # IMU dead reckoning from the true initial state: open loop only, small drift over 40 m
    imu = res["imu"]["aggregate"]
    assert set(imu) == {"open_loop"} and imu["open_loop"]["ate_m"] < 2.0
    assert imu["open_loop"]["nees"] is None  # dead reckoning has no per-frame covariances
    # evaluations run side by side and merged give the same report as one run
    import subprocess
    import sys

    for i, names in enumerate(([tiny_checkpoint.parent.name], ["radar-icp", "imu"])):
        (tmp_path / f"part{i}").mkdir()
        (tmp_path / f"part{i}" / "results.json").write_text(json.dumps({n: res[n] for n in names}))
    merge = [sys.executable, "benchmarks/merge_evaluations.py", str(tmp_path / "merged"),
             str(tmp_path / "part1"), str(tmp_path / "part0"), "--order", tiny_checkpoint.parent.name]
    repo = Path(__file__).resolve().parents[2]
    done = subprocess.run(merge, cwd=repo, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "merged" / "results.md").read_text() == (tmp_path / "ev" / "results.md").read_text()
    bad = subprocess.run(merge[:3] + [str(tmp_path / "part0"), str(tmp_path / "part0")], cwd=repo,
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "is in more than one part" in bad.stderr


def test_mean_motion_baseline(tiny_dataset, tmp_path):
    """Every frame gets the training split's mean relative pose, its spread as covariance."""
    from hybrid.config import load_config
    from hybrid.errors import DataError
    from hybrid.pipeline.evaluated_model import mean_motion

    cfg = load_config(None)
    mean, std = mean_motion(tiny_dataset / "train", cfg)
    targets = np.concatenate([[f.target for f in build_frames(BoreasSequence(p, cfg.data), cfg.data)]
                              for p in sorted((tiny_dataset / "train").iterdir()) if p.is_dir()])
    np.testing.assert_allclose(mean, targets.mean(0))
    np.testing.assert_allclose(std, targets.std(0))
    assert mean[0] > 0.5  # the tiny drives move forward ~1 m per radar frame
    evaluate(["baseline:mean-motion"], tiny_dataset, tmp_path / "ev", split="val", use_gnss=False)
    res = json.loads((tmp_path / "ev" / "results.json").read_text())["mean-motion"]
    assert res["aggregate"]["open_loop"]["ate_m"] > 0 and res["aggregate"]["smoothed"]["nees"] > 0
    empty = tmp_path / "nodata"
    (empty / "test").mkdir(parents=True)
    for p in (tiny_dataset / "val").iterdir():
        (empty / "test" / p.name).symlink_to(p)
    with pytest.raises(DataError, match=r"baseline:mean-motion: .*nodata/train holds no sequences"):
        evaluate(["baseline:mean-motion"], empty, tmp_path / "ev2", split="test")


def test_unknown_baseline_is_a_clear_error(tiny_dataset, tmp_path):
    from hybrid.errors import DataError

    with pytest.raises(DataError, match="unknown baseline 'baseline:lidar'"):
        evaluate(["baseline:lidar"], tiny_dataset, tmp_path / "ev", split="val")


def test_evaluate_cache_reuses_network_outputs(tiny_dataset, tiny_checkpoint, tmp_path, monkeypatch):
    """--cache: a rerun (also with other graph settings) reads the relative poses instead of
    running the network, and gives the same tables."""
    import shutil

    import hybrid.pipeline.evaluate_sequence as one_sequence
    import hybrid.pipeline.evaluated_model as models

    ckpt = tmp_path / "tinynet" / "best.pt"
    ckpt.parent.mkdir()
    shutil.copy(tiny_checkpoint, ckpt)
    cache = tmp_path / "cache"
    first = evaluate([ckpt], tiny_dataset, tmp_path / "ev1", split="val", use_gnss=False,
                     plots=False, cache_dir=cache)
    files = sorted((cache / "tinynet").glob("*.npz"))
    assert len(files) == len(list((tiny_dataset / "val").iterdir())) > 0

    def no_network(*args, **kwargs):
        raise AssertionError("the network ran although its outputs were cached")

    monkeypatch.setattr(models, "replay_sequence", no_network)
    assert evaluate([ckpt], tiny_dataset, tmp_path / "ev2", split="val", use_gnss=False,
                    plots=False, cache_dir=cache) == first
    inflated = evaluate([ckpt], tiny_dataset, tmp_path / "ev3", split="val", use_gnss=False,
                        plots=False, cache_dir=cache, overrides=("graph.learned_cov_scale=100",))
    nees = [json.loads((tmp_path / d / "results.json").read_text())["tinynet"]["aggregate"]
            ["smoothed"]["nees"] for d in ("ev1", "ev3")]
    assert inflated != first and nees[1] < nees[0]  # wider factors, smaller NEES
    # --open-loop-only: no factor graph, the same open-loop row as the full evaluation
    def no_graph(*args, **kwargs):
        raise AssertionError("the factor graph ran although --open-loop-only")

    monkeypatch.setattr(one_sequence, "smooth", no_graph)
    evaluate([ckpt], tiny_dataset, tmp_path / "ev5", split="val", plots=True, cache_dir=cache,
             open_loop_only=True)
    only = json.loads((tmp_path / "ev5" / "results.json").read_text())["tinynet"]["aggregate"]
    full = json.loads((tmp_path / "ev1" / "results.json").read_text())["tinynet"]["aggregate"]
    assert set(only) == {"open_loop"} and only["open_loop"] == full["open_loop"]
    assert list((tmp_path / "ev5" / "plots" / "tinynet").glob("*_trajectories.png"))
    # a truncated cache file is recomputed (here: by the network, which is switched off)
    files[0].write_bytes(files[0].read_bytes()[:100])
    with pytest.raises(AssertionError, match="the network ran"):
        evaluate([ckpt], tiny_dataset, tmp_path / "ev4", split="val", use_gnss=False,
                 plots=False, cache_dir=cache)


def test_relative_pose_cache_round_trip_and_keys(tiny_dataset, tmp_path):
    from hybrid.config import load_config
    from hybrid.engine.sources import load_relative_poses, save_relative_poses, source_id

    cfg = load_config(None)
    seq = BoreasSequence(sorted((tiny_dataset / "val").iterdir())[0], cfg.data)
    frames = build_frames(seq, cfg.data)
    rel = perturbed_ground_truth(frames, np.array([0.1, 0.1, 0.1, 0.01, 0.01, 0.01]), seed=3)
    import torch

    src = source_id({"data": "a"})
    assert src != source_id({"data": "b"}) and len(src) == 64
    w = {"a.weight": torch.zeros(3), "b.bias": torch.ones(2)}
    assert source_id({"data": "a"}, w) == source_id({"data": "a"}, dict(reversed(w.items())))
    assert source_id({"data": "a"}, w) != source_id({"data": "a"}, {**w, "b.bias": torch.zeros(2)})
    path = tmp_path / "c" / "seq.npz"
    save_relative_poses(path, rel, src)
    back, why = load_relative_poses(path, frames, src)
    assert why == "" and back.frames is frames and back.flags is None and back.masks == {}
    np.testing.assert_array_equal(back.pose, rel.pose)
    np.testing.assert_array_equal(back.cov, rel.cov)
    assert load_relative_poses(path, frames, source_id({"data": "b"}))[1].startswith(
        "made by other network weights")
    assert load_relative_poses(path, frames[1:], src)[1] == "made for other frames"
    assert load_relative_poses(tmp_path / "none.npz", frames, src) == (None, "no cache file")
    path.write_bytes(b"not a zip")
    rel2, why = load_relative_poses(path, frames, src)
    assert rel2 is None and why.startswith("unreadable")


def test_hybrid_metrics_on_run_sequence_files_prints_metrics_json(long_tiny_sequence, tiny_checkpoint,
                                                                  tmp_path, capsys):
    """The acceptance: each protocol's number in metrics.json is what `hybrid metrics` prints on
    the trajectory files run-sequence wrote (130 m: 100 m segments exist)."""
    out = tmp_path / "run"
    assert main(["run-sequence", str(long_tiny_sequence), "--checkpoint", str(tiny_checkpoint),
                 "--out", str(out)]) == 0
    capsys.readouterr()
    metrics = json.loads((out / "metrics.json").read_text())
    traj = out / "trajectories"
    for name in ("open_loop", "smoothed"):
        for key, path in (("kitti_2d", traj / f"kitti_2d/{name}_radar.txt"),
                          ("kitti_2d", traj / f"{name}_radar.tum"),
                          ("kitti_3d", traj / f"kitti_3d/{name}_applanix.txt")):
            expected = metrics[name][key]
            assert expected["t_err_pct"] is not None and expected["n_segments"] > 0
            assert main(["metrics", str(path), str(long_tiny_sequence), "--json"]) == 0
            printed = json.loads(capsys.readouterr().out)
            assert printed["protocol"] == key[-2:] and printed["n_segments"] == expected["n_segments"]
            for k in ("t_err_pct", "r_err_deg_per_m"):
                assert printed[k] == pytest.approx(expected[k], rel=1e-9), (name, path, k)
        assert metrics[name]["t_err_pct"] == metrics[name]["kitti_2d"]["t_err_pct"]
    # the 3d file is refused under the 2d protocol, with one line
    assert main(["metrics", str(traj / "kitti_3d/smoothed_applanix.txt"), str(long_tiny_sequence),
                 "--protocol", "2d"]) == 2
    assert "compares the radar frame" in capsys.readouterr().err
