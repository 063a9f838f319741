"""Tests of hybrid/inspect.py on tiny synthetic sequences."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "data"))
from synth import T0_US, Synth, write_sequence  # noqa: E402

from hybrid.data.config import DataConfig  # noqa: E402
from hybrid.errors import DataError  # noqa: E402
from hybrid.inspect import format_inspect, inspect_sequence  # noqa: E402


def test_counts_rates_length_weather(tmp_path: Path) -> None:
    path = write_sequence(tmp_path, Synth(n_radar=9, weather="rain"))
    report = inspect_sequence(path, DataConfig())
    json.dumps(report)  # plain types only (the CLI's --json)
    assert report["sequence"] == "boreas-sim-test" and report["weather"] == "rain"
    assert report["duration_s"] == pytest.approx(2.0)
    radar = report["sensors"]["radar"]
    assert radar["count"] == 9 and radar["rate_hz"] == pytest.approx(4.0) and radar["gaps"] == []
    assert report["sensors"]["camera"]["rate_hz"] == pytest.approx(10.0)
    assert report["sensors"]["imu (imu_raw.csv)"]["rate_hz"] == pytest.approx(200.0)
    assert report["sensors"]["gnss"]["count"] == 3
    # radar poses span 2.5 s at 6 m/s on a circle (chords slightly shorter than the arc)
    assert report["path_length_m"] == pytest.approx(6.0 * 2.5, rel=1e-3)
    assert report["radar_range_res_m"] == 0.5 and report["num_gaps"] == 0
    table = format_inspect(report)
    assert "weather    rain" in table and "path       15.0 m" in table
    assert any(line.startswith("radar ") and " 9 " in line for line in table.splitlines())


def test_gaps_are_reported(tmp_path: Path) -> None:
    spec = Synth(n_radar=8, drop_radar=(3, 4), camera_blackout_us=(T0_US + 450_000, T0_US + 900_000))
    report = inspect_sequence(write_sequence(tmp_path, spec), DataConfig())
    radar_gaps = report["sensors"]["radar"]["gaps"]
    assert radar_gaps == [{"t_us": T0_US + 500_000, "length_s": 0.75}]
    assert len(report["sensors"]["camera"]["gaps"]) == 1 and report["num_gaps"] == 2
    assert "0.750 s" in format_inspect(report)


def test_known_weather_without_metadata(tmp_path: Path) -> None:
    path = write_sequence(tmp_path, Synth(name="boreas-2021-04-29-15-55", n_radar=3,
                                          with_metadata=False, with_camera=False, with_gnss=False))
    report = inspect_sequence(path)
    assert report["weather"] == "rain" and report["sensors"]["camera"]["count"] == 0
    assert "gnss" not in report["sensors"] and report["radar_range_res_m"] == 0.0596
    format_inspect(report)


def test_not_a_sequence_raises(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"empty/radar: required folder not found"):
        (tmp_path / "empty" / "applanix").mkdir(parents=True)
        (tmp_path / "empty" / "calib").mkdir()
        inspect_sequence(tmp_path / "empty")
