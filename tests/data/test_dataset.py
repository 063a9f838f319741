"""Tests of hybrid/data/dataset.py: item layout of ARCHITECTURE.md, windows, invalid sensors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from synth import RADAR_PERIOD_US, T0_US, Synth, write_sequence

from hybrid.data.camera import read_camera_png
from hybrid.data.config import DataConfig
from hybrid.data.dataset import FrameWindowDataset, collate, window_starts
from hybrid.data.frames import GapWarning, build_frames
from hybrid.data.radar import decode_radar_png, polar_to_cartesian
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import DataError

torch.set_num_threads(1)
CFG = DataConfig(radar_cart_px=32, radar_cart_res_m=0.75, camera_height=12, camera_width=16,
                 imu_samples=8, window=3)


@pytest.fixture(scope="module")
def seq_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_sequence(tmp_path_factory.mktemp("ds"), Synth(n_radar=7))


def test_item_layout(seq_dir: Path) -> None:
    ds = FrameWindowDataset([seq_dir], CFG)
    assert len(ds) == 4  # 6 frames, windows of 3, stride 1
    item = ds[1]
    W, P = 3, 32
    expected = {"radar": ((W + 1, 1, P, P), torch.float32), "camera": ((W + 1, 3, 12, 16), torch.float32),
                "camera_valid": ((W + 1,), torch.bool), "radar_valid": ((W + 1,), torch.bool),
                "imu": ((W, 8, 6), torch.float32), "target": ((W, 6), torch.float32),
                "t_us": ((W + 1,), torch.int64)}
    for key, (shape, dtype) in expected.items():
        assert tuple(item[key].shape) == shape and item[key].dtype == dtype, key
    assert item["sequence"] == "boreas-sim-test" and item["index"] == 1
    np.testing.assert_array_equal(item["t_us"].numpy(), T0_US + RADAR_PERIOD_US * np.arange(1, 5))
    assert bool(item["radar_valid"].all()) and bool(item["camera_valid"].all())
    assert 0.0 <= float(item["camera"].min()) and float(item["camera"].max()) <= 1.0


def test_item_content_matches_the_reader(seq_dir: Path) -> None:
    ds = FrameWindowDataset([seq_dir], CFG, window=2, stride=1)
    seq = ds.sequences[0]
    frames = build_frames(seq, CFG)
    item = ds[2]
    scan = decode_radar_png(seq.radar_path(3), seq.range_res_m)
    np.testing.assert_array_equal(item["radar"][1, 0].numpy(), polar_to_cartesian(scan, 32, 0.75))
    rgb = read_camera_png(frames[2].camera_path1, 12, 16)
    np.testing.assert_allclose(item["camera"][1].numpy(), rgb.transpose(2, 0, 1) / 255.0, atol=1e-7)
    np.testing.assert_allclose(item["target"].numpy(), np.stack([frames[2].target, frames[3].target]),
                               rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(item["imu"][0].numpy(), frames[2].imu_resampled, rtol=1e-6)


def test_stride_and_collate(seq_dir: Path) -> None:
    ds = FrameWindowDataset([seq_dir, BoreasSequence(seq_dir, CFG)], CFG, window=2, stride=2)
    assert len(ds) == 6  # per sequence: starts 0, 2, 4 of 6 frames
    batch = collate([ds[0], ds[4]])
    assert tuple(batch["radar"].shape) == (2, 3, 1, 32, 32)
    assert tuple(batch["imu"].shape) == (2, 2, 8, 6)
    assert batch["index"].tolist() == [0, 2] and batch["sequence"] == ["boreas-sim-test"] * 2
    with pytest.raises(DataError, match=r"collate: empty batch"):
        collate([])


def test_windows_do_not_cross_dropped_frames(tmp_path: Path) -> None:
    path = write_sequence(tmp_path, Synth(n_radar=9, drop_radar=(4,)))
    with pytest.warns(GapWarning):
        ds = FrameWindowDataset([path], CFG, window=2)
    # frames 0,1,2 | 4,5,6 (index 3 spans the gap): windows start at frames 0,1 and 4,5
    assert [ds[i]["index"] for i in range(len(ds))] == [0, 1, 4, 5]
    for i in range(len(ds)):
        assert np.all(np.diff(ds[i]["t_us"].numpy()) == RADAR_PERIOD_US)


def test_window_starts() -> None:
    class F:  # only follows_gap / imu_gap / has_target matter
        def __init__(self, gap: bool, imu_gap: bool = False, has_target: bool = True) -> None:
            self.follows_gap = gap
            self.imu_gap = imu_gap
            self.has_target = has_target
    frames = [F(g) for g in (True, False, False, False, True, False)]
    assert window_starts(frames, 2, 1) == [0, 1, 2, 4]
    assert window_starts(frames, 3, 2) == [0]
    assert window_starts(frames, 7, 1) == []
    # a frame in an IMU gap splits the run and is never part of a window
    frames = [F(True), F(False), F(False, True), F(False), F(False)]
    assert window_starts(frames, 2, 1) == [0, 3]
    assert window_starts([F(True, True), F(False), F(False)], 2, 1) == [1]
    # so does a frame without a ground-truth target
    frames = [F(True), F(False), F(False, has_target=False), F(False), F(False)]
    assert window_starts(frames, 2, 1) == [0, 3]


def test_corrupt_radar_and_camera_become_invalid(tmp_path: Path) -> None:
    path = write_sequence(tmp_path, Synth(n_radar=4))
    seq = BoreasSequence(path, CFG)
    frames = build_frames(seq, CFG)
    bad_radar = seq.radar_path(1)
    bad_radar.write_bytes(bad_radar.read_bytes()[:30])
    frames[1].camera_path1.write_bytes(b"")  # camera image of radar stamp 2
    item = FrameWindowDataset([seq], CFG, window=3)[0]
    assert item["radar_valid"].tolist() == [True, False, True, True]
    assert float(item["radar"][1].abs().max()) == 0.0
    assert item["camera_valid"].tolist() == [True, True, False, True]
    assert float(item["camera"][2].abs().max()) == 0.0


def test_camera_gap_is_invalid_per_stamp(tmp_path: Path) -> None:
    blackout = (T0_US + 450_000, T0_US + 900_000)
    path = write_sequence(tmp_path, Synth(n_radar=6, camera_blackout_us=blackout))
    with pytest.warns(GapWarning):
        ds = FrameWindowDataset([path], CFG, window=5)
    # stamps 2 and 3 (0.5 s, 0.75 s) have no image within 0.1 s; 1 and 4 have one (0.28 s,
    # 0.98 s) although their frames touch the 0.38 .. 0.98 s gap: validity is per stamp
    assert ds[0]["camera_valid"].tolist() == [True, True, False, False, True, True]


def test_bad_window_raises(seq_dir: Path) -> None:
    with pytest.raises(DataError, match=r"window and stride must be >= 1, got 0, 1"):
        FrameWindowDataset([seq_dir], CFG, window=0)


def test_load_window_any_length(seq_dir: Path) -> None:
    ds = FrameWindowDataset([seq_dir], CFG, window=2)
    whole = ds.load_window(0, 0, 6)
    assert tuple(whole["radar"].shape) == (7, 1, 32, 32) and tuple(whole["target"].shape) == (6, 6)
    np.testing.assert_array_equal(whole["target"][2:4].numpy(), ds[2]["target"].numpy())
    with pytest.raises(DataError, match=r"boreas-sim-test: no frames at 9\.\.10"):
        ds.load_window(0, 9, 2)
