"""Tests of hybrid/metrics.py: pyboreas-compatible KITTI metric, ATE, RPE, NEES."""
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
from hybrid.metrics import (ate, evaluate_prediction_file, flatten_2d, kitti_metrics,
                            load_ground_truth, nees, rpe, umeyama_se3)
from hybrid.trajectory import Trajectory, write_boreas_odometry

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
    res = evaluate_prediction_file(DEMO / f"pred/3d/{SEQ}.txt", DEMO / f"gt/{SEQ}")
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
    res2 = kitti_metrics(gt, gt, dim=2)  # pyboreas flattens only the ground truth
    # Distances come from the flattened ground truth (exact 1 m steps); first frame every 4 frames.
    assert res2.n_segments == len(_expected_segments(n, 4))
    assert res2.t_err_pct > 0.1
    assert kitti_metrics(gt, gt, dim=2, flatten_pred=True).t_err_pct == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="dim must be 2 or 3, got 4"):
        kitti_metrics(gt, gt, dim=4)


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
    with pytest.raises(DataError, match="path of 49.0 m over 50 matched poses is shorter than the shortest KITTI segment \\(100 m\\)"):
        kitti_metrics(gt, gt)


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
    assert len(gt) == len(traj) - 10
    np.testing.assert_allclose(gt.T_world_sensor, traj.T_world_sensor[5:-5], atol=1e-8)
    write_boreas_odometry(tmp_path / "boreas-sim.txt", traj)
    res = evaluate_prediction_file(tmp_path / "boreas-sim.txt", seq)
    assert res.t_err_pct == pytest.approx(0.0, abs=1e-6) and res.n_segments > 0
    (seq / "applanix/radar_poses.csv").unlink()
    with pytest.raises(DataError, match="no applanix/lidar_poses.csv or applanix/radar_poses.csv"):
        load_ground_truth(seq)

