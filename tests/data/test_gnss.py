"""Tests of hybrid/data/gnss.py: round trip and malformed files."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hybrid.data.gnss import GnssFixes, read_gnss_csv, write_gnss_csv
from hybrid.errors import DataError, SyncError

T0_US = 1_630_000_000_000_000
HEADER = "GPSTime,easting,northing,altitude,std_east,std_north,std_up"


def test_round_trip_is_exact(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    fixes = GnssFixes(T0_US + 1_000_000 * np.arange(5), rng.normal(size=(5, 3)) * 1e5 + 4.8e6,
                      rng.uniform(0.1, 3.0, (5, 3)))
    path = tmp_path / "gnss.csv"
    write_gnss_csv(path, fixes)
    assert path.read_text().splitlines()[0] == HEADER
    back = read_gnss_csv(path)
    np.testing.assert_array_equal(back.t_us, fixes.t_us)
    np.testing.assert_array_equal(back.pos_enu, fixes.pos_enu)
    np.testing.assert_array_equal(back.sigma_enu_m, fixes.sigma_enu_m)


def test_header_only_file_is_an_empty_outage(tmp_path: Path) -> None:
    path = tmp_path / "gnss.csv"
    write_gnss_csv(path, GnssFixes(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3))))
    assert len(read_gnss_csv(path)) == 0


def test_columns_map_to_enu(tmp_path: Path) -> None:
    path = tmp_path / "gnss.csv"
    path.write_text(f"{HEADER}\n{T0_US},1.5,2.5,3.5,0.1,0.2,0.3\n")
    fixes = read_gnss_csv(path)
    np.testing.assert_array_equal(fixes.pos_enu[0], [1.5, 2.5, 3.5])
    np.testing.assert_array_equal(fixes.sigma_enu_m[0], [0.1, 0.2, 0.3])


def _write(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "gnss.csv"
    path.write_text(f"{HEADER}\n{T0_US},1,2,3,0.5,0.5,1\n" + body)
    return path


def test_zero_sigma_raises(tmp_path: Path) -> None:
    path = _write(tmp_path, f"\n{T0_US + 10},1,2,3,0.5,0,1\n")
    with pytest.raises(DataError, match=r"gnss\.csv:4: GNSS sigma must be > 0 m"):
        read_gnss_csv(path)


def test_nan_raises(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"gnss\.csv:3: column northing is nan"):
        read_gnss_csv(_write(tmp_path, f"{T0_US + 10},1,nan,3,0.5,0.5,1\n"))


def test_wrong_column_count_raises(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"gnss\.csv:3: expected 7 comma-separated columns"):
        read_gnss_csv(_write(tmp_path, f"{T0_US + 10},1,2,3,0.5,0.5,1,9\n"))


def test_non_numeric_raises(tmp_path: Path) -> None:
    with pytest.raises(DataError, match=r"gnss\.csv:3: column std_up is not a number: 'x'"):
        read_gnss_csv(_write(tmp_path, f"{T0_US + 10},1,2,3,0.5,0.5,x\n"))


def test_duplicate_stamp_raises(tmp_path: Path) -> None:
    with pytest.raises(SyncError, match=r"gnss\.csv:3: duplicate GNSS stamp"):
        read_gnss_csv(_write(tmp_path, f"{T0_US},1,2,3,0.5,0.5,1\n"))


def test_wrong_header_and_missing_file_raise(tmp_path: Path) -> None:
    path = tmp_path / "gnss.csv"
    path.write_text("GPSTime,x,y,z,sx,sy,sz\n")
    with pytest.raises(DataError, match=r"gnss\.csv:1: wrong GNSS header"):
        read_gnss_csv(path)
    with pytest.raises(DataError, match=r"GNSS file not found: .*missing\.csv"):
        read_gnss_csv(tmp_path / "missing.csv")
