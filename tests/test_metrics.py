"""Tests of the metrics: pyboreas-compatible KITTI drift (hybrid/kitti.py, hybrid/protocols.py), ATE,
RPE (hybrid/trajectory_errors.py), NEES (hybrid/nees.py) and the result record (hybrid/metrics.py)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hybrid.constants import KITTI_LENGTHS_M
from hybrid.data.calib import Calibration, write_calibration
from hybrid.data.poses import PoseTable, write_pose_csv
from hybrid.errors import DataError, SyncError
from hybrid.geometry import boreas_rotation, compose_relative, inverse, make_pose, rot_x, rot_z, so3_exp
from hybrid.data.poses import read_pose_csv
from hybrid.geometry import boreas_angles
from hybrid.kitti import has_kitti_segments, kitti_metrics, segment_errors
from hybrid.metrics import evaluate_prediction_file, evaluate_trajectory
from hybrid.nees import consistency, nees
from hybrid.protocols import flatten_2d, in_protocol_frame, load_ground_truth
from hybrid.trajectory_errors import ate, rpe, umeyama_se3
from hybrid.trajectory import Trajectory, read_frame, read_tum, write_boreas_odometry

DEMO = Path("/work/shared/boreas-demo")
SEQ = "boreas-2021-08-05-13-34"


def _straight(n: int = 1200, step_m: float = 1.0, dt_us: int = 100_000) -> Trajectory:
    """Straight drive along x, ``step_m`` per frame; cumulative distances are exact integers."""
    T = make_pose(np.tile(np.eye(3), (n, 1, 1)), np.stack([np.arange(n) * step_m, np.zeros(n), np.zeros(n)], 1))
    return Trajectory(np.arange(n, dtype=np.int64) * dt_us, T)


def _wiggly(n: int = 1500, seed: int = 1) -> Trajectory:
    rng = np.random.default_rng(seed)
    rel = make_pose(so3_exp(rng.normal(0, [0.002, 0.002, 0.02], (n - 1, 3))),
                    np.column_stack([rng.uniform(0.8, 1.2, n - 1), rng.normal(0, 0.02, (n - 1, 2))]))
    return Trajectory(np.arange(n, dtype=np.int64) * 100_000, compose_relative(np.eye(4), rel))


def _expected_segments(n: int, step: int) -> list[tuple[int, int]]:
    """(first, length) of the segments of ``_straight(n)``: last frame = first + L + 1."""
    return [(f, L) for f in range(0, n, step) for L in KITTI_LENGTHS_M if f + L + 1 <= n - 1]


def test_acceptance_real_pyboreas_fixture() -> None:
    """DESIGN §4 reference: t_err 1.1094 %, r_err 0.00442 deg/m."""
    res = evaluate_prediction_file(DEMO / f"pred/3d/{SEQ}.txt", DEMO / f"gt/{SEQ}", "3d").kitti
    assert res.t_err_pct == pytest.approx(1.1094, abs=5e-4)
    assert res.r_err_deg_per_m == pytest.approx(0.00442, abs=2e-5)
    assert res.r_err_deg_per_100m == pytest.approx(100 * res.r_err_deg_per_m)
    assert sum(row["n_segments"] for row in res.per_length) == res.n_segments == 8092
    d = json.loads(json.dumps(res.to_dict()))
    assert set(d) == {"t_err_pct", "r_err_deg_per_m", "r_err_deg_per_100m", "per_length"}
    assert [row["length_m"] for row in d["per_length"]] == list(KITTI_LENGTHS_M)
    assert set(d["per_length"][0]) == {"length_m", "t_err_pct", "r_err_deg_per_100m", "n_segments"}


def test_real_ground_truth_is_applanix_frame_in_enu() -> None:
    gt = load_ground_truth(DEMO / f"gt/{SEQ}")
    assert len(gt) == 10790  # the lidar span lies inside the camera span: nothing cropped
    # Applanix y axis is forward: it follows the direction of travel (DESIGN §4)
    step = np.diff(gt.positions, axis=0)
    fast = np.linalg.norm(step, axis=1) > 0.5
    cos = np.einsum("ni,ni->n", gt.T_world_sensor[:-1][fast, :3, 1], step[fast] / np.linalg.norm(step[fast], axis=1)[:, None])
    assert np.median(cos) > 0.999


def test_zero_for_perfect_prediction_and_se3_invariance() -> None:
    gt = _wiggly()
    assert kitti_metrics(gt, gt).t_err_pct == pytest.approx(0.0, abs=1e-9)
    pred = Trajectory(gt.t_us, compose_relative(np.eye(4), gt.relative_poses() @ make_pose(rot_z(1e-3), [0.01, 0, 0])))
    base = kitti_metrics(gt, pred)
    assert base.t_err_pct > 0.5 and base.r_err_deg_per_m > 0.01
    moved = kitti_metrics(gt, pred.transformed(make_pose(rot_x(0.3) @ rot_z(2.0), [4e6, -1e3, 50.0])))
    assert moved.t_err_pct == pytest.approx(base.t_err_pct, rel=1e-6)
    assert moved.r_err_deg_per_m == pytest.approx(base.r_err_deg_per_m, rel=1e-6)


def test_constant_yaw_bias_known_rotation_error() -> None:
    n, yaw_rad = 1200, 1e-4
    gt = _straight(n)
    pred = Trajectory(gt.t_us, compose_relative(np.eye(4), gt.relative_poses() @ make_pose(rot_z(yaw_rad), [0, 0, 0])))
    res = kitti_metrics(gt, pred)
    segs = _expected_segments(n, 10)
    expected = np.mean([(L + 1) * yaw_rad / L for _, L in segs])  # a segment spans L + 1 frames
    assert res.n_segments == len(segs)
    assert res.r_err_deg_per_m == pytest.approx(np.degrees(expected), rel=1e-9)
    row = {r["length_m"]: r for r in res.per_length}[100]
    assert row["r_err_deg_per_100m"] == pytest.approx(100 * np.degrees(101 * yaw_rad / 100), rel=1e-9)


def test_scale_drift_known_translation_error() -> None:
    n, scale = 1200, 0.02
    gt = _straight(n)
    pred = _straight(n, step_m=1.0 + scale)
    res = kitti_metrics(gt, pred)
    expected = np.mean([scale * (L + 1) / L for _, L in _expected_segments(n, 10)])
    assert res.t_err_pct == pytest.approx(100 * expected, rel=1e-9)
    assert res.r_err_deg_per_m == 0.0


def test_2d_step_and_flattening() -> None:
    n = 1200
    gt3 = _straight(n)
    T = gt3.T_world_sensor.copy()
    T[:, 2, 3] = np.sin(np.arange(n) / 50.0)  # hills
    T[:, :3, :3] = rot_x(0.02)  # constant pitch-like tilt
    gt = Trajectory(gt3.t_us, T)
    res2 = kitti_metrics(gt, gt, "2d")  # both flattened
    # Distances come from the flattened ground truth (exact 1 m steps); first frame every 4 frames.
    assert res2.n_segments == len(_expected_segments(n, 4))
    assert res2.t_err_pct == pytest.approx(0.0, abs=1e-9)
    # pyboreas flattens only the ground truth: the unflattened prediction then scores > 0
    _, t_err, _ = segment_errors(flatten_2d(gt.T_world_sensor), gt.T_world_sensor, 4)
    assert 100 * t_err.mean() > 0.1
    assert kitti_metrics(gt, gt, 2).n_segments == res2.n_segments  # the devkit's dim names work
    with pytest.raises(ValueError, match="unknown odometry protocol 4"):
        kitti_metrics(gt, gt, 4)


def test_flatten_2d_rounds_roll_pitch_to_multiples_of_pi() -> None:
    R = boreas_rotation(np.array([np.pi - 0.01, 0.02]), np.array([0.01, -0.03]), np.array([0.7, -2.0]))
    flat = flatten_2d(make_pose(R, np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])))
    np.testing.assert_allclose(flat[:, :3, 3], [[1, 2, 0], [4, 5, 0]])
    np.testing.assert_allclose(flat[0, :3, :3], boreas_rotation(np.pi, 0.0, 0.7), atol=1e-12)  # radar: z down
    np.testing.assert_allclose(flat[1, :3, :3], boreas_rotation(0.0, 0.0, -2.0), atol=1e-12)


def test_association_by_interpolation() -> None:
    gt = _straight(1200)  # constant velocity: interpolation is exact
    offset = gt.t_us[:-1] + 50_000
    pred = Trajectory(np.concatenate([[gt.t_us[3]], offset[3:]]),
                      make_pose(np.tile(np.eye(3), (len(offset) - 2, 1, 1)),
                                np.column_stack([np.concatenate([[3.0], offset[3:] / 100_000]),
                                                 np.zeros((len(offset) - 2, 2))])))
    res = kitti_metrics(gt, pred)
    assert res.t_err_pct == pytest.approx(0.0, abs=1e-9)
    assert res.n_segments == len(_expected_segments(1200 - 4, 10))  # gt frames 0-2 and the last dropped
    with pytest.raises(SyncError, match="overlaps the ground truth .* at 0 stamps"):
        kitti_metrics(gt, Trajectory(gt.t_us + 10**9, gt.T_world_sensor))


def test_too_short_for_kitti() -> None:
    gt = _straight(50)
    with pytest.raises(DataError, match="path of 49.0 m over 50 matched poses is not longer than the shortest KITTI segment \\(100 m\\)"):
        kitti_metrics(gt, gt)


def test_cut_off_is_strictly_longer_than_100_m() -> None:
    """The one cut-off (pyboreas' ``dist[l] > dist[f] + L``): 100.0 m has no segment, 101 m one."""
    exactly = _straight(101)
    assert exactly.path_length_m() == 100.0 and not has_kitti_segments(exactly)
    with pytest.raises(DataError, match="not longer than the shortest KITTI segment"):
        kitti_metrics(exactly, exactly)
    longer = _straight(102)
    assert has_kitti_segments(longer) and kitti_metrics(longer, longer).n_segments == 1


def test_umeyama_recovers_transform() -> None:
    rng = np.random.default_rng(7)
    src = rng.normal(0, 10, (50, 3))
    T = make_pose(so3_exp(np.array([0.3, -1.0, 2.5])), [100.0, -5.0, 3.0])
    np.testing.assert_allclose(umeyama_se3(src, src @ T[:3, :3].T + T[:3, 3]), T, atol=1e-10)


def test_ate() -> None:
    gt = _wiggly()
    T = make_pose(rot_z(1.0), [10.0, 20.0, 30.0])
    exact = ate(gt, gt.transformed(T))
    assert exact.rmse_m == pytest.approx(0.0, abs=1e-8) and exact.rmse_anchored_m == pytest.approx(0.0, abs=1e-8)
    np.testing.assert_allclose(exact.T_gt_pred, inverse(T), atol=1e-8)
    rng = np.random.default_rng(3)
    noise = rng.normal(0, 0.1, (len(gt), 3))
    noisy = Trajectory(gt.t_us, make_pose(gt.T_world_sensor[:, :3, :3], gt.positions + noise))
    res = ate(gt, noisy)
    assert res.rmse_m == pytest.approx(np.sqrt(np.mean(np.sum(noise**2, 1))), rel=0.02)
    assert res.n_poses == len(gt)


def test_rpe_known_bias() -> None:
    gt = _wiggly()
    bias = make_pose(rot_z(np.radians(0.5)), [0.03, -0.04, 0.0])
    pred = Trajectory(gt.t_us, compose_relative(np.eye(4), gt.relative_poses() @ bias))
    res = rpe(gt, pred, 1)
    assert res.trans_rmse_m == pytest.approx(0.05, rel=1e-9)
    assert res.rot_rmse_deg == pytest.approx(0.5, rel=1e-6)  # acos near 1: ~1e-8 precision
    assert res.n_pairs == len(gt) - 1
    with pytest.raises(ValueError, match="delta_frames must be >= 1, got 0"):
        rpe(gt, pred, 0)


def test_nees() -> None:
    out = nees(np.array([[1.0, 2.0], [0.0, 3.0]]), np.array([np.diag([1.0, 4.0]), np.diag([2.0, 9.0])]))
    np.testing.assert_allclose(out, [2.0, 1.0])
    rng = np.random.default_rng(0)  # chi-square mean = d
    L = np.tril(rng.normal(size=(3, 3))) + 3 * np.eye(3)
    C = L @ L.T
    e = rng.normal(size=(20000, 3)) @ L.T
    assert np.mean(nees(e, np.tile(C, (20000, 1, 1)))) == pytest.approx(3.0, rel=0.03)
    with pytest.raises(ValueError, match=r"expected errors \(N, d\) and covs \(N, d, d\), got \(2, 2\) and \(2, 3, 3\)"):
        nees(np.zeros((2, 2)), np.zeros((2, 3, 3)))


def _table(traj: Trajectory) -> PoseTable:
    n = len(traj)
    return PoseTable(traj.t_us, traj.T_world_sensor, np.zeros((n, 3)), np.zeros((n, 3)))


def test_evaluate_radar_fallback_and_camera_crop(tmp_path: Path) -> None:
    seq = tmp_path / "boreas-sim"
    (seq / "applanix").mkdir(parents=True)
    T_applanix_lidar = make_pose(rot_z(0.7), [0.02, -0.01, 0.32])
    calib = Calibration(T_applanix_lidar, T_radar_lidar=make_pose(rot_x(np.pi) @ rot_z(0.5), [0.0, 0.0, 0.21]))
    write_calibration(seq / "calib", calib)
    t0 = 1628184886518266
    enu_applanix = _wiggly(1200).transformed(make_pose(rot_z(0.3), [623425.0, 4848821.0, 150.0]))
    traj = Trajectory(enu_applanix.t_us + t0, enu_applanix.T_world_sensor)
    enu_radar = Trajectory(traj.t_us, traj.T_world_sensor @ calib.T_applanix_radar)
    write_pose_csv(seq / "applanix/radar_poses.csv", _table(enu_radar))
    write_pose_csv(seq / "applanix/camera_poses.csv", _table(traj[5:-5]))
    gt = load_ground_truth(seq)
    # pyboreas' crop: from the first stamp >= the first camera stamp up to, excluding, the first
    # stamp >= the last camera stamp
    assert len(gt) == len(traj) - 11
    np.testing.assert_allclose(gt.T_world_sensor, traj.T_world_sensor[5:-6], atol=1e-8)
    write_boreas_odometry(tmp_path / "boreas-sim.txt", traj)
    res = evaluate_prediction_file(tmp_path / "boreas-sim.txt", seq, "3d").kitti
    assert res.t_err_pct == pytest.approx(0.0, abs=1e-6) and res.n_segments > 0
    (seq / "applanix/radar_poses.csv").unlink()
    with pytest.raises(DataError, match="no applanix/lidar_poses.csv or applanix/radar_poses.csv"):
        load_ground_truth(seq)



# --------------------------------------------------------------------------------------------
# The devkit's own values (tests/fixtures/pyboreas_values.json, benchmarks/pyboreas_values.py)
# --------------------------------------------------------------------------------------------

FIXTURES = Path(__file__).resolve().parent / "fixtures"
DEVKIT = json.loads((FIXTURES / "pyboreas_values.json").read_text())


def _values_script():
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "pyboreas_values.py"
    spec = importlib.util.spec_from_file_location("pyboreas_values", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _assert_devkit(res, expected: dict) -> None:
    assert res.t_err_pct == pytest.approx(expected["t_err_pct"], rel=1e-3)
    assert res.r_err_deg_per_m == pytest.approx(expected["r_err_deg_per_m"], rel=1e-3)
    assert res.n_segments == expected["n_segments"]
    ours = {row["length_m"]: row for row in res.per_length}
    for row in expected["per_length"]:
        assert ours[row["length_m"]]["n_segments"] == row["n_segments"]
        assert ours[row["length_m"]]["t_err_pct"] == pytest.approx(row["t_err_pct"], rel=1e-3)
        assert ours[row["length_m"]]["r_err_deg_per_100m"] == pytest.approx(
            100 * row["r_err_deg_per_m"], rel=1e-3)


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    """The drifted prediction of the committed simulated sequence, evaluated and written."""
    script = _values_script()
    out = tmp_path_factory.mktemp("pyboreas") / "trajectories"
    return script.sim_sequence(), out, script.evaluate_drifted(script.sim_sequence(), out)


@pytest.mark.parametrize("protocol", ["2d", "3d"])
def test_both_protocols_equal_pyboreas_on_the_written_files(sim_run, protocol) -> None:
    seq, out, result = sim_run
    expected = DEVKIT[f"sim_kitti_{protocol}"]
    _assert_devkit(result.kitti(protocol), expected)
    assert len(result.protocols[protocol].ground_truth) == expected["n_poses"]
    # `hybrid metrics` on the written protocol file (its frame from the file name) prints the same
    frame = "radar" if protocol == "2d" else "applanix"
    again = evaluate_prediction_file(out / f"kitti_{protocol}/drifted_{frame}.txt", seq)
    assert again.protocol.value == protocol
    assert again.kitti.t_err_pct == pytest.approx(result.kitti(protocol).t_err_pct, rel=1e-9)
    tum = evaluate_prediction_file(out / f"kitti_{protocol}/drifted_{frame}.tum", seq)
    assert tum.kitti.t_err_pct == pytest.approx(result.kitti(protocol).t_err_pct, rel=1e-9)


def test_native_radar_file_scores_the_2d_protocol_and_ate_equals_evo(sim_run) -> None:
    seq, out, result = sim_run
    native = evaluate_prediction_file(out / "drifted_radar.txt", seq)  # unflattened, radar frame
    assert native.protocol.value == "2d"
    assert native.kitti.t_err_pct == pytest.approx(result.kitti("2d").t_err_pct, rel=1e-9)
    assert result.ate.rmse_m == pytest.approx(DEVKIT["sim_ape"]["ape_rmse_m"], rel=1e-6)
    gt = read_tum(out / "gt/drifted_radar.tum")
    pred = read_tum(out / "drifted_radar.tum")
    assert np.array_equal(gt.t_us, pred.t_us) and read_frame(out / "gt/drifted_radar.tum") == "radar"
    d = result.to_dict()
    assert d["kitti_2d"]["t_err_pct"] == d["t_err_pct"] == result.kitti("2d").t_err_pct
    assert d["kitti_3d"]["t_err_pct"] == result.kitti("3d").t_err_pct
    assert d["kitti_3d"]["frame"] == "applanix" and d["ate_m"] == result.ate.rmse_m
    json.dumps(d)


@pytest.mark.parametrize("protocol", ["2d", "3d"])
def test_real_drive_radar_prediction_equals_pyboreas(tmp_path, protocol) -> None:
    """The same drift on the real demo drive's radar poses: pyboreas' compute_kitti_metrics."""
    result = _values_script().evaluate_drifted(DEMO / "gt" / SEQ, tmp_path)
    _assert_devkit(result.kitti(protocol), DEVKIT[f"demo_radar_kitti_{protocol}"])


def test_real_fixture_equals_pyboreas() -> None:
    res = evaluate_prediction_file(DEMO / f"pred/3d/{SEQ}.txt", DEMO / f"gt/{SEQ}", "3d").kitti
    _assert_devkit(res, DEVKIT["demo_kitti_3d"])


def test_true_roll_and_pitch_score_zero_once_flattened(sim_run) -> None:
    seq, _, _ = sim_run
    table = read_pose_csv(seq / "applanix/radar_poses.csv")
    truth = Trajectory(table.t_us, table.T_enu_sensor)
    rph = boreas_angles(truth.T_world_sensor[:, :3, :3])
    assert np.ptp(rph[:, 1]) > 0.01  # the real drive's pitch varies
    gt2 = load_ground_truth(seq, "2d")
    assert kitti_metrics(gt2, truth, "2d").t_err_pct == pytest.approx(0.0, abs=1e-6)
    # without flattening the prediction (pyboreas' radar evaluation of a 3D trajectory) it does not
    _, t_err, _ = segment_errors(gt2.T_world_sensor, truth.T_world_sensor, 4)
    assert 100 * t_err.mean() > 0.3


def test_frame_mismatch_is_refused(sim_run) -> None:
    seq, out, _ = sim_run
    with pytest.raises(DataError, match="in the applanix frame, but protocol 2d compares the radar frame"):
        evaluate_prediction_file(out / "kitti_3d/drifted_applanix.txt", seq, "2d")
    with pytest.raises(DataError, match="in the radar frame, but protocol 3d"):
        evaluate_prediction_file(out / "drifted_radar.tum", seq, "3d")
    with pytest.raises(DataError, match="the file says frame 'radar', --frame says 'applanix'"):
        evaluate_prediction_file(out / "drifted_radar.tum", seq, frame="applanix")
    with pytest.raises(DataError, match="declares no frame; pass --frame"):
        evaluate_prediction_file(DEMO / f"pred/3d/{SEQ}.txt", DEMO / f"gt/{SEQ}")
    assert evaluate_prediction_file(DEMO / f"pred/3d/{SEQ}.txt", DEMO / f"gt/{SEQ}",
                                    frame="applanix").protocol.value == "3d"


def test_cli_metrics_mismatch_is_one_line_exit_2(sim_run, capsys) -> None:
    from hybrid.cli import main

    seq, out, result = sim_run
    assert main(["metrics", str(out / "kitti_3d/drifted_applanix.txt"), str(seq), "--protocol", "2d"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "protocol 2d compares the radar frame" in err
    assert main(["metrics", str(out / "kitti_3d/drifted_applanix.txt"), str(seq), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    expected = result.protocols["3d"].to_dict()
    assert set(printed) == set(expected) and printed["n_poses"] == expected["n_poses"]
    assert printed["t_err_pct"] == pytest.approx(expected["t_err_pct"], rel=1e-9)


def test_no_ground_truth_leaves_the_protocols_out(tmp_path) -> None:
    pred = _wiggly(300)
    (tmp_path / "seq").mkdir()
    result = evaluate_trajectory("smoothed", pred, tmp_path / "seq", np.eye(4))
    d = result.to_dict()
    assert d["kitti_2d"] is None and d["kitti_3d"] is None and d["t_err_pct"] is None
    assert d["ate_m"] is None
    files = result.write_trajectories(tmp_path / "out")
    assert sorted(f.name for f in files) == ["smoothed_radar.tum", "smoothed_radar.txt"]


def test_consistency_known_answer() -> None:
    e = np.array([[0.5, 3.0], [-1.5, 0.1]])
    C = np.tile(np.eye(2), (2, 1, 1))
    res = consistency(e, C)
    assert res["nees"] == pytest.approx(np.mean([0.25 + 9.0, 2.25 + 0.01]))
    assert res["cov_1sigma"] == 0.5 and res["cov_2sigma"] == 0.75


def test_in_protocol_frame_both_ways_and_refusals() -> None:
    radar = _wiggly(50)
    T_applanix_radar = make_pose(rot_x(np.pi) @ rot_z(0.4), [0.1, -0.2, 0.5])
    applanix = in_protocol_frame(radar, "radar", "3d", T_applanix_radar)
    np.testing.assert_allclose(applanix.T_world_sensor @ T_applanix_radar, radar.T_world_sensor, atol=1e-12)
    back = in_protocol_frame(applanix, "applanix", "2d", T_applanix_radar)
    np.testing.assert_allclose(back.T_world_sensor, radar.T_world_sensor, atol=1e-12)
    assert in_protocol_frame(radar, "radar", "2d") is radar
    with pytest.raises(DataError, match="a lidar-frame trajectory cannot be evaluated under protocol 3d"):
        in_protocol_frame(radar, "lidar", "3d", T_applanix_radar)
    with pytest.raises(DataError, match="a radar-frame trajectory cannot be evaluated under protocol 3d"):
        in_protocol_frame(radar, "radar", "3d")  # no extrinsic to convert with
