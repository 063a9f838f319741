"""Tests of hybrid/data/sequence.py on tiny synthetic Boreas sequences (tests/data/synth.py)."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from synth import RADAR_PERIOD_US, T0_US, Synth, write_sequence

from hybrid.constants import GRAVITY_MPS2, RADAR_RANGE_RES_M, RADAR_RANGE_RES_NEW_M
from hybrid.data.config import DataConfig
from hybrid.data.imu import ImuFrame
from hybrid.data.sequence import BoreasSequence, find_sequences, radar_range_res_m
from hybrid.errors import DataError, SyncError


@pytest.fixture(scope="module")
def seq_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_sequence(tmp_path_factory.mktemp("seq"), Synth(n_radar=6))


def test_discovery_and_lazy_listing(seq_dir: Path) -> None:
    seq = BoreasSequence(seq_dir, DataConfig())
    assert len(seq) == 6 and seq.name == "boreas-sim-test"
    np.testing.assert_array_equal(seq.radar_stamps_us, T0_US + RADAR_PERIOD_US * np.arange(6))
    assert len(seq.camera_stamps_us) == 16 and np.all(np.diff(seq.camera_stamps_us) > 0)
    assert seq.weather == "snow"
    assert seq.range_res_m == 0.5 and seq.radar_bins == 48
    scan = seq.load_radar(2)
    assert scan.t_us == seq.radar_stamps_us[2] and scan.power.shape == (32, 48)
    img = seq.load_camera(0, 12, 16)
    assert img.shape == (12, 16, 3) and img.dtype == np.uint8
    cfg = DataConfig()
    assert seq.load_camera(0).shape == (cfg.camera_height, cfg.camera_width, 3)  # configured size


def test_imu_frames_and_gravity_are_explicit(seq_dir: Path) -> None:
    raw = BoreasSequence(seq_dir, DataConfig(imu_file="imu_raw"))
    as_file = raw.imu("imu")
    assert as_file.frame is ImuFrame.IMU and as_file.gravity_included
    # default raw frame is x back, y left, z down: gravity reads -g on z, the left turn -z
    np.testing.assert_allclose(as_file.acc[0], [0.0, 6.0 * 0.3, -GRAVITY_MPS2], atol=1e-12)
    body = raw.imu()
    assert body.frame is ImuFrame.APPLANIX and body is raw.imu_body()
    np.testing.assert_allclose(body.acc[0], [-6.0 * 0.3, 0.0, GRAVITY_MPS2], atol=1e-12)
    np.testing.assert_allclose(body.omega[0], [0.0, 0.0, 0.3], atol=1e-12)
    post = BoreasSequence(seq_dir, DataConfig(imu_file="imu"))
    assert post.imu().frame is ImuFrame.APPLANIX and not post.imu().gravity_included
    np.testing.assert_allclose(post.imu().acc + [0, 0, GRAVITY_MPS2], body.acc, atol=1e-12)
    np.testing.assert_allclose(post.imu("imu").acc[:, 2], -post.imu().acc[:, 2])  # raw z down
    assert post.imu("imu").frame is ImuFrame.IMU
    flagged = BoreasSequence(seq_dir, DataConfig(imu_file="imu", imu_gravity="included"))
    assert flagged.imu().gravity_included


def test_poses_calib_gnss(seq_dir: Path) -> None:
    seq = BoreasSequence(seq_dir)
    assert len(seq.poses("radar")) == 8 and seq.poses("radar") is seq.poses("radar")
    assert seq.calib.T_applanix_radar.shape == (4, 4)
    assert len(seq.gnss()) == 2
    with pytest.raises(DataError, match=r"camera_poses\.csv: ground-truth pose file not found"):
        seq.poses("camera")
    with pytest.raises(DataError, match=r"unknown pose sensor 'sonar'"):
        seq.poses("sonar")


def test_weather_from_known_table_and_unknown(tmp_path: Path) -> None:
    known = write_sequence(tmp_path, Synth(name="boreas-2021-01-26-11-22", n_radar=2,
                                           with_metadata=False, with_camera=False))
    assert BoreasSequence(known).weather == "snow"
    other = write_sequence(tmp_path, Synth(name="boreas-2021-08-05-13-34", n_radar=2,
                                           with_metadata=False, with_camera=False))
    assert BoreasSequence(other).weather == "unknown"
    assert BoreasSequence(other).gnss() is not None


def test_range_resolution_rules() -> None:
    assert radar_range_res_m("boreas-2021-08-05-13-34", {}) == RADAR_RANGE_RES_M
    assert radar_range_res_m("boreas-2021-09-21-10-00", {}) == RADAR_RANGE_RES_NEW_M
    assert radar_range_res_m("boreas-2021-09-20-23-59", {}) == RADAR_RANGE_RES_M
    assert radar_range_res_m("boreas-2021-08-05-13-34", {"radar": {"range_res_m": 0.1}}) == 0.1
    assert radar_range_res_m("x", {"radar": {"range_res_m": 0.1}}, override=0.2) == 0.2
    with pytest.raises(DataError, match=r"boreas-sim-x: cannot tell the radar range resolution"):
        radar_range_res_m("boreas-sim-x", {})
    with pytest.raises(DataError, match=r"metadata\.yaml: radar\.range_res_m must be a number > 0"):
        radar_range_res_m("boreas-sim-x", {"radar": {"range_res_m": -1}})


def test_no_gnss_no_camera(tmp_path: Path) -> None:
    path = write_sequence(tmp_path, Synth(n_radar=2, with_gnss=False, with_camera=False))
    seq = BoreasSequence(path)
    assert seq.gnss() is None and len(seq.camera_stamps_us) == 0


def test_corrupt_scan_only_fails_when_loaded(tmp_path: Path) -> None:
    path = write_sequence(tmp_path, Synth(n_radar=3))
    victim = sorted((path / "radar").iterdir())[1]
    victim.write_bytes(victim.read_bytes()[:40])
    seq = BoreasSequence(path)  # listing never opens images
    seq.load_radar(0)
    with pytest.raises(DataError, match=rf"{victim.name}: corrupt or truncated radar PNG"):
        seq.load_radar(1)


def test_wrong_bin_count_vs_metadata(tmp_path: Path) -> None:
    path = write_sequence(tmp_path, Synth(n_radar=2, extra_metadata={
        "radar": {"range_res_m": 0.5, "range_bins": 99}}))
    with pytest.raises(DataError, match=r"radar PNG has 48 range bins .* expected 99"):
        BoreasSequence(path).load_radar(0)


# --- malformed layouts ----------------------------------------------------------------------

@pytest.fixture()
def fresh(tmp_path: Path, seq_dir: Path) -> Path:
    out = tmp_path / seq_dir.name
    shutil.copytree(seq_dir, out)
    return out


def test_missing_root_raises(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"nowhere: sequence folder not found"):
        BoreasSequence(tmp_path / "nowhere")


@pytest.mark.parametrize("sub", ["applanix", "calib", "radar"])
def test_missing_required_folder_raises(fresh: Path, sub: str) -> None:
    shutil.rmtree(fresh / sub)
    with pytest.raises(DataError, match=rf"{sub}: required folder not found"):
        BoreasSequence(fresh)


def test_missing_imu_file_raises(fresh: Path) -> None:
    (fresh / "applanix" / "imu_raw.csv").unlink()
    with pytest.raises(DataError, match=r"imu_raw\.csv: IMU file not found \(data\.imu_file = imu_raw\)"):
        BoreasSequence(fresh, DataConfig(imu_file="imu_raw"))
    assert len(BoreasSequence(fresh, DataConfig(imu_file="imu"))) == 6


def test_missing_calibration_raises(fresh: Path) -> None:
    (fresh / "calib" / "T_applanix_lidar.txt").unlink()
    with pytest.raises(DataError, match=r"T_applanix_lidar\.txt: required calibration file"):
        BoreasSequence(fresh).calib


def test_empty_radar_folder_raises(fresh: Path) -> None:
    for p in (fresh / "radar").iterdir():
        p.unlink()
    with pytest.raises(DataError, match=r"radar: no radar scans"):
        BoreasSequence(fresh)


def test_badly_named_scan_raises(fresh: Path) -> None:
    first = sorted((fresh / "radar").iterdir())[0]
    first.rename(fresh / "radar" / "scan_001.png")
    with pytest.raises(DataError, match=r"scan_001\.png: file name is not a 16-digit µs timestamp"):
        BoreasSequence(fresh)


def test_duplicate_stamp_names_raise(fresh: Path) -> None:
    first = sorted((fresh / "radar").iterdir())[0]
    shutil.copy(first, fresh / "radar" / f"{int(first.stem) * 1000}.png")  # same stamp in ns
    with pytest.raises(SyncError, match=r"duplicate stamp"):
        BoreasSequence(fresh)


def test_malformed_metadata_raises(fresh: Path) -> None:
    (fresh / "metadata.yaml").write_text("weather: [unclosed\n")
    with pytest.raises(DataError, match=r"metadata\.yaml: not valid YAML: line 2"):
        BoreasSequence(fresh).weather
    (fresh / "metadata.yaml").write_text("- a list\n")
    with pytest.raises(DataError, match=r"metadata\.yaml: expected a mapping"):
        BoreasSequence(fresh).metadata


def test_find_sequences(tmp_path: Path) -> None:
    for name in ("boreas-b", "boreas-a"):
        write_sequence(tmp_path, Synth(name=name, n_radar=2, with_camera=False))
    (tmp_path / "notes").mkdir()
    found = find_sequences(tmp_path)
    assert [p.name for p in found] == ["boreas-a", "boreas-b"]
    assert find_sequences(found[0]) == [found[0]]
    with pytest.raises(DataError, match=r"notes: no Boreas sequence found"):
        find_sequences(tmp_path / "notes")
    with pytest.raises(DataError, match=r"absent: folder not found"):
        find_sequences(tmp_path / "absent")


# --- DataConfig through the project's YAML loader --------------------------------------------

def test_data_config_modes_load_from_overrides() -> None:
    from hybrid.config import config_from_dict, config_to_dict, load_config
    from hybrid.data.config import ImuFile, ImuGravity, PoseFrame
    cfg = load_config(None, ["data.imu_file=imu", "data.imu_gravity=included",
                             "data.pose_frame=applanix", "data.radar_range_res_m=0.1"])
    assert cfg.data.imu_file is ImuFile.IMU and cfg.data.imu_gravity is ImuGravity.INCLUDED
    assert cfg.data.pose_frame is PoseFrame.APPLANIX and cfg.data.radar_range_res_m == 0.1
    assert config_from_dict(config_to_dict(cfg)) == cfg


@pytest.mark.parametrize("override,message", [
    ("data.imu_file=imu_cooked", r"data\.imu_file: 'imu_cooked' is not one of \['imu_raw', 'imu'\]"),
    ("data.max_gap_imu_s=0", r"data\.max_gap_imu_s must be > 0"),
    ("data.window=0", r"data\.window must be a positive integer"),
    ("data.imu_samples=1", r"data\.imu_samples must be >= 2"),
])
def test_data_config_rejects_bad_values(override: str, message: str) -> None:
    from hybrid.config import load_config
    from hybrid.errors import ConfigError
    with pytest.raises(ConfigError, match=message):
        load_config(None, [override])
