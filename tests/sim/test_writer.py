"""The writer: exact Boreas layout, read back by the reader, consistent ground truth, determinism."""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
import yaml

from hybrid.constants import RADAR_AZIMUTHS
from hybrid.data.frames import build_frames
from hybrid.data.radar import decode_radar_png
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import SimulationError
from hybrid.geometry import so3_log
from hybrid.sim.config import FaultConfig
from hybrid.sim.trajectory_spec import parse_trajectory_spec, sequence_name
from hybrid.sim.writer import simulate_sequence

APPLANIX_FILES = {"radar_poses.csv", "camera_poses.csv", "lidar_poses.csv", "gps_post_process.csv",
                  "imu.csv", "imu_raw.csv", "gnss.csv"}
CALIB_FILES = {"T_applanix_lidar.txt", "T_radar_lidar.txt", "T_camera_lidar.txt", "P_camera.txt",
               "T_applanix_imu.txt"}


def _hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def test_layout_and_metadata(tiny_seq, tiny_cfg):
    assert tiny_seq.name == "boreas-sim-snow-proc30-s7"
    assert {p.name for p in tiny_seq.iterdir()} == {"applanix", "calib", "radar", "camera", "metadata.yaml"}
    assert {p.name for p in (tiny_seq / "applanix").iterdir()} == APPLANIX_FILES
    assert {p.name for p in (tiny_seq / "calib").iterdir()} == CALIB_FILES
    meta = yaml.safe_load((tiny_seq / "metadata.yaml").read_text())
    assert meta["weather"] == "snow" and meta["seed"] == 7 and meta["strength"] == 1.0
    assert meta["trajectory"] == "procedural:30"
    assert meta["radar"]["range_res_m"] == 0.25 and meta["radar"]["range_bins"] == 128
    assert meta["radar"]["azimuths"] == RADAR_AZIMUTHS
    assert (meta["camera"]["width"], meta["camera"]["height"]) == (160, 128)
    assert meta["imu"]["gyro_noise_density_dps_rthz"] == tiny_cfg.imu.gyro_noise_density_dps_rthz
    assert meta["gnss"]["rate_hz"] == tiny_cfg.gnss.rate_hz
    assert meta["code_version"] and "faults" in meta
    assert not list(tiny_seq.parent.glob(".*tmp"))  # the temporary folder was renamed away


def test_reader_reads_everything(tiny_seq):
    seq = BoreasSequence(tiny_seq)
    meta = seq.metadata
    assert seq.weather == "snow" and seq.range_res_m == 0.25 and seq.radar_bins == 128
    assert len(seq) == meta["radar"]["scans"] >= 12
    assert len(seq.camera_stamps_us) == meta["camera"]["images"]
    scan = seq.load_radar(3)
    assert scan.power.shape == (RADAR_AZIMUTHS, 128) and scan.valid.all()
    assert np.all(np.diff(scan.azimuth_t_us) > 0)
    assert 240_000 < scan.azimuth_t_us[-1] - scan.azimuth_t_us[0] < 250_000  # one 4 Hz sweep
    img = seq.load_camera(5, 128, 160)
    assert img.shape == (128, 160, 3) and img.std() > 5  # a real picture, not a flat image
    assert seq.gnss() is not None and len(seq.imu()) > 1000
    frames = build_frames(seq)
    assert len(frames) == len(seq) - 1
    assert all(f.camera_path0 is not None for f in frames)


def test_inspect_reports_the_weather(tiny_seq):
    from hybrid.inspect import inspect_sequence

    report = inspect_sequence(tiny_seq)
    assert report["weather"] == "snow" and report["num_gaps"] == 0
    assert 0.85 * 30.0 < report["path_length_m"] <= 30.0  # radar stamps span most of the piece


def test_stamps_follow_boreas(tiny_seq):
    seq = BoreasSequence(tiny_seq)
    radar = seq.poses("radar")
    np.testing.assert_array_equal(radar.t_us, seq.radar_stamps_us)
    for i in (0, len(seq) - 1):  # file stamp = stamp of azimuth floor(400/2) - 1 = 199
        scan = decode_radar_png(seq.radar_path(i), 0.25, 128)
        assert int(seq.radar_path(i).stem) == scan.azimuth_t_us[199] == scan.t_us
    np.testing.assert_array_equal(np.diff(seq.radar_stamps_us), 250_000)
    # Every pose file's stamp text is the sensor file's name (the devkit builds names from it).
    for sensor, folder in (("radar", "radar"), ("camera", "camera")):
        rows = (tiny_seq / "applanix" / f"{sensor}_poses.csv").read_text().splitlines()[1:]
        stamps = [r.split(",")[0] for r in rows]
        assert all(len(t) == 16 for t in stamps)
        assert stamps == sorted(p.stem for p in (tiny_seq / folder).glob("*.png"))
    np.testing.assert_array_equal(seq.poses("camera").t_us, seq.camera_stamps_us)
    np.testing.assert_array_equal(np.diff(seq.camera_stamps_us), 100_000)
    np.testing.assert_array_equal(np.diff(seq.poses("applanix").t_us), 5000)  # 200 Hz
    np.testing.assert_array_equal(np.diff(seq.imu().t_us), 5000)


@pytest.mark.parametrize("sensor", ["applanix", "radar", "camera", "lidar"])
def test_velocity_and_angular_velocity_columns_match_the_poses(tiny_seq, sensor):
    gt = BoreasSequence(tiny_seq).poses(sensor)
    T, t = gt.T_enu_sensor, gt.t_us * 1e-6
    dt = t[2:] - t[:-2]
    v_fd = (T[2:, :3, 3] - T[:-2, :3, 3]) / dt[:, None]
    tol = 0.02 if sensor == "applanix" else 0.15  # central differences at 200 Hz vs 4-10 Hz
    np.testing.assert_allclose(gt.vel_enu[1:-1], v_fd, atol=tol)
    w_fd = so3_log(np.swapaxes(T[:-2, :3, :3], 1, 2) @ T[2:, :3, :3]) / dt[:, None]
    np.testing.assert_allclose(gt.omega_sensor[1:-1], w_fd, atol=tol / 5)


def test_sensor_poses_are_rigidly_mounted(tiny_seq):
    seq = BoreasSequence(tiny_seq)
    app, radar = seq.poses("applanix"), seq.poses("radar")
    T_app = app.interpolate(radar.t_us)
    np.testing.assert_allclose(T_app @ seq.calib.T_applanix_radar, radar.T_enu_sensor, atol=1e-3)
    # radar x and camera z (optical axis) look forward (Applanix y)
    assert (seq.calib.T_applanix_radar[:3, 0] @ [0, 1, 0]) > 0.99
    assert (seq.calib.T_applanix_camera[:3, 2] @ [0, 1, 0]) > 0.99


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path, tiny_seq, tiny_cfg):
    again = simulate_sequence(tmp_path, "procedural:30", "snow", 7, tiny_cfg, workers=2)
    assert _hashes(again) == _hashes(tiny_seq)  # also: worker count does not change the bytes
    other = simulate_sequence(tmp_path, "procedural:30", "snow", 8, tiny_cfg)
    h_a, h_b = _hashes(tiny_seq), _hashes(other)
    assert h_a["calib/P_camera.txt"] == h_b["calib/P_camera.txt"]
    assert h_a["applanix/imu.csv"] != h_b["applanix/imu.csv"]
    assert not set(h_a.values()) & {h for k, h in h_b.items() if k.startswith(("radar/", "camera/"))}


def test_existing_target_and_overwrite(tmp_path, tiny_cfg):
    first = simulate_sequence(tmp_path, "procedural:15", "sunny", 1, tiny_cfg, name="seq")
    with pytest.raises(SimulationError, match="seq: already exists"):
        simulate_sequence(tmp_path, "procedural:15", "sunny", 1, tiny_cfg, name="seq")
    (first / "stale.txt").write_text("x")
    again = simulate_sequence(tmp_path, "procedural:15", "sunny", 1, tiny_cfg, name="seq",
                              overwrite=True)
    assert again == first and not (again / "stale.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq"]


def test_failure_leaves_no_partial_sequence(tmp_path, tiny_cfg):
    with pytest.raises(SimulationError, match="radar_drop:500"):
        simulate_sequence(tmp_path, "procedural:15", "sunny", 1, tiny_cfg,
                          faults=FaultConfig(radar_drop=500))
    assert list(tmp_path.iterdir()) == []


def test_trajectory_specs():
    assert str(parse_trajectory_spec("procedural")) == "procedural:1000"
    spec = parse_trajectory_spec("boreas-demo:boreas-2021-08-05-13-34:500:1000")
    assert (spec.seq, spec.start_m, spec.length_m) == ("boreas-2021-08-05-13-34", 500.0, 1000.0)
    assert sequence_name(spec, "fog", 3) == "boreas-sim-fog-demo20210805-500-1000-s3"


@pytest.mark.parametrize("spec, message", [
    ("helix:100", "expected boreas-demo:SEQ:START_M:LENGTH_M or procedural"),
    ("procedural:abc", "lengths must be numbers"),
    ("procedural:-5", "LENGTH_M > 0"),
    ("boreas-demo:boreas-2021-08-05-13-34:100", "expected boreas-demo:SEQ:START_M:LENGTH_M"),
])
def test_bad_trajectory_spec(spec, message):
    with pytest.raises(SimulationError, match=message):
        parse_trajectory_spec(spec)


def test_unknown_weather(tmp_path, tiny_cfg):
    with pytest.raises(SimulationError, match="unknown weather 'hail'; valid: sunny, overcast"):
        simulate_sequence(tmp_path, "procedural:15", "hail", 1, tiny_cfg)


def test_piece_too_short_for_radar(tmp_path, tiny_cfg):
    with pytest.raises(SimulationError, match="radar revolutions fit"):
        simulate_sequence(tmp_path, "boreas-demo:boreas-2021-08-05-13-34:2000:10", "sunny", 1, tiny_cfg)
