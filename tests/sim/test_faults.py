"""Fault injection: spec parsing, per-fault helpers, and a faulted sequence the reader survives."""
from __future__ import annotations


import numpy as np
import pytest

from hybrid.configio import build_dataclass
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import ConfigError, DataError, SimulationError
from hybrid.sim.config import BlackoutMode, FaultConfig, sensor_rng
from hybrid.sim.faults import (dropped_radar_scans, imu_keep, jitter_stamps, parse_fault_specs,
                               truncate_file)
from hybrid.sim.writer import simulate_sequence

SPECS = ("camera_blackout:1.0:1.6:missing", "radar_drop:2", "imu_gap:2.0:2.5", "jitter:400",
         "corrupt:radar", "corrupt:camera")


def test_parse_all_fault_specs():
    cfg = parse_fault_specs(SPECS)
    assert cfg.camera_blackouts == ((1.0, 1.6),)
    assert cfg.camera_blackout_mode is BlackoutMode.MISSING
    assert cfg.radar_drop == 2 and cfg.imu_gaps == ((2.0, 2.5),)
    assert cfg.timestamp_jitter_us == 400.0 and cfg.corrupt == ("radar", "camera")
    more = parse_fault_specs(["radar_drop:1", "camera_blackout:3:4"], cfg)  # adds to a base
    assert more.radar_drop == 3 and more.camera_blackouts == ((1.0, 1.6), (3.0, 4.0))
    assert parse_fault_specs([]) == FaultConfig() and not FaultConfig().any


@pytest.mark.parametrize("spec, message", [
    ("smoke:1", "unknown fault 'smoke'"),
    ("camera_blackout:1", "expected 2 number"),
    ("camera_blackout:1:2:grey", "mode must be 'black' or 'missing'"),
    ("imu_gap:a:b", "are not numbers"),
    ("radar_drop:1.5", "N must be a whole number"),
    ("corrupt:lidar", "unknown sensor"),
    ("imu_gap:3:1", "must have 0 <= start < end"),
    ("jitter:50000", "timestamp_jitter_us must be in"),
])
def test_bad_fault_spec(spec, message):
    with pytest.raises(SimulationError, match=message):
        parse_fault_specs([spec])


def test_bad_fault_config_key():
    with pytest.raises(ConfigError, match="unknown config key.*sim.faults.radar_drops"):
        build_dataclass(FaultConfig, {"radar_drops": 2}, "sim.faults")


def test_helpers():
    cfg = FaultConfig(radar_drop=3, imu_gaps=((1.0, 2.0),), timestamp_jitter_us=3000.0)
    dropped = dropped_radar_scans(20, cfg, sensor_rng(0, "x"))
    assert len(dropped) == 3 and min(dropped) >= 2 and max(dropped) <= 17
    with pytest.raises(SimulationError, match="radar_drop:3: the sequence has only 4 radar scans"):
        dropped_radar_scans(4, cfg, sensor_rng(0, "x"))
    np.testing.assert_array_equal(imu_keep(np.array([0.5, 1.0, 1.5, 2.0]), cfg), [1, 0, 0, 1])
    t = np.arange(0, 10_000_000, 100_000, dtype=np.int64)
    j = jitter_stamps(t, 100_000, cfg, sensor_rng(0, "j"))
    assert np.all(np.diff(j) > 0) and 1000 < np.std(j - t) < 5000
    np.testing.assert_array_equal(jitter_stamps(t, 100_000, FaultConfig(), sensor_rng(0, "j")), t)


def test_truncate_file(tmp_path):
    p = tmp_path / "a.png"
    p.write_bytes(bytes(range(200)))
    truncate_file(p)
    assert p.read_bytes() == bytes(range(100))


@pytest.fixture(scope="module")
def faulted(tmp_path_factory, tiny_cfg):
    out = tmp_path_factory.mktemp("faults")
    clean = simulate_sequence(out, "procedural:30", "rain", 9, tiny_cfg, name="clean")
    bad = simulate_sequence(out, "procedural:30", "rain", 9, tiny_cfg,
                            faults=parse_fault_specs(SPECS), name="faulted")
    black = simulate_sequence(out, "procedural:30", "rain", 9, tiny_cfg,
                              faults=parse_fault_specs(["camera_blackout:1.0:1.6"]), name="black")
    return clean, bad, black


def test_faulted_sequence_has_each_fault(faulted):
    clean, bad, _ = faulted
    c, f = BoreasSequence(clean), BoreasSequence(bad)
    meta = f.metadata["faults"]
    assert len(meta["dropped_radar_scans"]) == 2
    assert len(f.radar_stamps_us) == len(c.radar_stamps_us) - 2
    # Camera blackout [1.0, 1.6) s: the 6 images at 1.05 ... 1.55 s are absent.
    assert len(c.camera_stamps_us) - len(f.camera_stamps_us) == 6
    t0 = c.metadata["t0_us"]
    frame = lambda t_us: np.round((t_us - t0 - 50_000) / 1e5)  # noqa: E731 - index on the 10 Hz grid
    missing = np.setdiff1d(frame(c.camera_stamps_us), frame(f.camera_stamps_us))
    np.testing.assert_array_equal(missing, np.arange(10, 16))
    # IMU gap [2.0, 2.5) s: 100 rows fewer in both files, none inside.
    imu = f.imu()
    assert len(c.imu()) - len(imu) == 100
    rel = (imu.t_us - t0) * 1e-6
    assert not np.any((rel >= 2.0) & (rel < 2.5))
    # Jitter: reported stamps off the nominal grid; poses are written at the reported stamps.
    np.testing.assert_array_equal(f.poses("camera").t_us, f.camera_stamps_us)
    np.testing.assert_array_equal(f.poses("radar").t_us, f.radar_stamps_us)
    assert np.any(np.diff(f.camera_stamps_us) != 100_000)
    # Corrupt files: truncated PNGs that the reader rejects with a DataError.
    assert sorted(p.split("/")[0] for p in meta["corrupted_files"]) == ["camera", "radar"]
    radar_bad = bad / meta["corrupted_files"][0]
    with pytest.raises(DataError):
        f.load_radar(f._radar_paths.index(radar_bad))


def test_black_blackout_writes_black_images(faulted):
    clean, _, black = faulted
    s = BoreasSequence(black)
    assert len(s.camera_stamps_us) == len(BoreasSequence(clean).camera_stamps_us)
    t_rel = (s.camera_stamps_us - s.metadata["t0_us"]) * 1e-6
    for i, t in enumerate(t_rel):
        img = s.load_camera(i)
        assert (img.max() == 0) == (1.0 <= t < 1.6), t


def test_faults_do_not_change_the_other_sensors(faulted):
    clean, _, black = faulted
    for sub in ("applanix/imu.csv", "applanix/radar_poses.csv", "applanix/gnss.csv"):
        assert (clean / sub).read_bytes() == (black / sub).read_bytes()
    first_radar = sorted((clean / "radar").iterdir())[0].name
    assert (clean / "radar" / first_radar).read_bytes() == (black / "radar" / first_radar).read_bytes()
