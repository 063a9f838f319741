"""KISS-ICP baseline: point extraction, per-azimuth deskew, and drift on a simulated drive."""
from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np
import pytest

pytest.importorskip("kiss_icp")

from hybrid.baselines.kiss_icp import KissIcpConfig, pose_at_stamp, require_kiss_icp, scan_points
from hybrid.constants import RADAR_RANGE_OFFSET_M
from hybrid.data.radar import RadarScan
from hybrid.errors import ConfigError
from hybrid.geometry import se3_exp, se3_log


def _scan(power: np.ndarray, res_m: float = 0.25) -> RadarScan:
    A = power.shape[0]
    t_us = 1_000_000 + np.arange(A, dtype=np.int64) * 625
    encoder = (np.arange(A) * 5600 // A).astype(np.uint16)
    return RadarScan.from_azimuths(t_us, encoder, power.astype(np.uint8), res_m)


def test_scan_points_keeps_k_strongest_above_threshold_in_range_gate():
    cfg = KissIcpConfig(k_strongest=2, min_power=71, min_range_m=2.5, max_range_m=20.0)
    A, R = 8, 100  # 0.25 m bins: bin b at b * 0.25 + offset m
    power = np.zeros((A, R))
    power[0, [20, 40, 60]] = [200, 150, 100]  # k = 2 keeps the two strongest
    power[1, 30] = 70  # not above 70/255
    power[2, 30] = 71
    power[3, 5] = 250  # 1.25 m: inside min_range
    power[4, 90] = 250  # 22.5 m: beyond max_range
    scan = _scan(power)
    pts = scan_points(scan, cfg)
    r = np.linalg.norm(pts.xyz[:, :2], axis=1)
    got = sorted(zip(np.round(np.arctan2(pts.xyz[:, 1], pts.xyz[:, 0]), 6), np.round(r, 6)))
    az = scan.azimuths_rad
    want = sorted([(round(az[0], 6), round(20 * 0.25 + RADAR_RANGE_OFFSET_M, 6)),
                   (round(az[0], 6), round(40 * 0.25 + RADAR_RANGE_OFFSET_M, 6)),
                   (round(az[2], 6), round(30 * 0.25 + RADAR_RANGE_OFFSET_M, 6))])
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert np.all(pts.xyz[:, 2] == 0)
    # each point carries its own azimuth's stamp relative to the scan stamp
    rows = [0, 0, 2]
    np.testing.assert_allclose(sorted(pts.dt_s), sorted((scan.azimuth_t_us[rows] - scan.t_us) * 1e-6))


def test_package_deskew_corrects_to_the_last_stamp():
    """The convention :class:`KissRadarOdometry` relies on: kiss-icp rescales a cloud's stamps to
    [0, 1] and moves each point by ``Exp((s - 1) log(dT))``, i.e. to the time of the last point."""
    from kiss_icp.preprocess import Preprocessor

    delta = se3_exp(np.array([0.0, 0.0, 0.1, 2.0, 0.3, 0.0]))  # one frame's motion
    p = np.array([[10.0, 5.0, 0.0]] * 3)
    stamps = np.array([-0.125, 0.0, 0.124])  # s = 0, ~0.5, 1
    out = Preprocessor(max_range=100.0, min_range=0.0, deskew=True, max_num_threads=1).preprocess(
        p, stamps, delta)
    for point, t in zip(out, stamps):
        s = (t - stamps[0]) / (stamps[-1] - stamps[0])
        T = se3_exp((s - 1.0) * se3_log(delta))
        np.testing.assert_allclose(point, T[:3, :3] @ p[0] + T[:3, 3], atol=1e-9)


def test_pose_at_stamp_moves_back_along_constant_velocity():
    xi = np.array([0.01, -0.02, 0.3, 9.0, 0.5, 0.1])  # [rad/s, m/s]
    T_at = lambda t: se3_exp(xi * t)  # a constant-velocity trajectory
    T_last, dt, lead = T_at(1.1), 0.25, 0.1249
    delta = np.linalg.inv(T_at(1.1 - dt)) @ T_last
    np.testing.assert_allclose(pose_at_stamp(T_last, delta, dt, lead), T_at(1.1 - lead), atol=1e-12)
    np.testing.assert_array_equal(pose_at_stamp(T_last, delta, 0.0, lead), T_last)  # no motion yet


def test_missing_package_is_one_config_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "kiss_icp", None)
    with pytest.raises(ConfigError, match="pip install"):
        require_kiss_icp()


@pytest.fixture(scope="module")
def drive_80m(tmp_path_factory):
    """An 80 m procedural drive with tiny camera/IMU settings and the default 68 m radar range."""
    from hybrid.sim.writer import simulate_sequence
    from tiny import tiny_sim_config

    cfg = tiny_sim_config()
    cfg = dataclasses.replace(cfg, radar=dataclasses.replace(cfg.radar, range_bins=272))
    root = tmp_path_factory.mktemp("kiss")
    simulate_sequence(root / "train", "procedural:80", "sunny", 5, cfg)
    return root


def test_kiss_icp_drift_is_far_below_mean_motion(drive_80m, tmp_path):
    """``hybrid evaluate``'s open loop: KISS-ICP against the mean-motion baseline (whose mean is
    taken from this very drive, the best a sensor-blind constant can do)."""
    from hybrid.pipeline.evaluate import evaluate
    from tiny import write_tiny_config

    cfg_path = write_tiny_config(tmp_path / "tiny.yaml")
    evaluate(["baseline:kiss-icp", "baseline:mean-motion"], drive_80m, tmp_path / "e",
             split="train", open_loop_only=True, plots=False, config_path=cfg_path)
    res = json.loads((tmp_path / "e" / "results.json").read_text())
    kiss = res["kiss-icp"]["sequences"][0]["open_loop"]["ate_m"]
    mean = res["mean-motion"]["sequences"][0]["open_loop"]["ate_m"]
    assert kiss < 0.2 * mean, (kiss, mean)
    assert kiss < 1.5  # m over 80 m


def test_cli_without_kiss_icp_is_one_line_exit_2(drive_80m, monkeypatch, tmp_path, capsys):
    from hybrid.cli import main

    monkeypatch.setitem(sys.modules, "kiss_icp", None)
    code = main(["evaluate", "--checkpoint", "baseline:kiss-icp", "--data", str(drive_80m),
                 "--split", "train", "--out", str(tmp_path / "e")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "kiss-icp" in err[0] and "pip install" in err[0]
