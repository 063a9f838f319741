"""Tests of hybrid/data/frames.py: known relative poses, IMU per frame, gap handling."""
from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from synth import (RADAR_PERIOD_US, T0_US, Synth, body_pose, calibration, radar_stamps,
                   write_sequence)

from hybrid.constants import GRAVITY_MPS2
from hybrid.data.config import DataConfig
from hybrid.data.frames import GapWarning, build_frames, camera_for_stamp, find_gaps
from hybrid.data.imu import ImuData, write_imu_csv
from hybrid.data.poses import read_pose_csv
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import DataError
from hybrid.geometry import pose_to_vec, relative

SPEC = Synth(n_radar=6)


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory) -> BoreasSequence:
    return BoreasSequence(write_sequence(tmp_path_factory.mktemp("frames"), SPEC))


def _expected_targets(spec: Synth, frame: str) -> np.ndarray:
    T_enu_b = body_pose(spec, radar_stamps(spec))
    if frame == "radar":
        T_enu_b = T_enu_b @ calibration().T_applanix_radar
    return np.stack([pose_to_vec(relative(T_enu_b[k], T_enu_b[k + 1]))
                     for k in range(spec.n_radar - 1)])


def test_frames_have_known_relative_poses(seq: BoreasSequence) -> None:
    frames = build_frames(seq, DataConfig())
    assert [f.index for f in frames] == list(range(5))
    np.testing.assert_allclose(np.stack([f.target for f in frames]),
                               _expected_targets(SPEC, "radar"), atol=1e-9)
    # Radar frame: x forward, z down -> forward motion on +x, a left turn is negative yaw.
    assert frames[0].target[0] == pytest.approx(1.5, abs=0.01)
    assert frames[0].target[5] == pytest.approx(-0.3 * 0.25, abs=1e-9)
    f = frames[2]
    assert (f.t0_us, f.t1_us) == (T0_US + 2 * RADAR_PERIOD_US, T0_US + 3 * RADAR_PERIOD_US)
    assert f.radar_path0.name == f"{f.t0_us}.png" and f.dt_s == 0.25
    np.testing.assert_allclose(f.T_rel_gt[:3, 3], f.target[:3])
    assert frames[0].follows_gap and not any(fr.follows_gap for fr in frames[1:])


def test_applanix_pose_frame(seq: BoreasSequence) -> None:
    frames = build_frames(seq, DataConfig(pose_frame="applanix"))
    targets = np.stack([f.target for f in frames])
    np.testing.assert_allclose(targets, _expected_targets(SPEC, "applanix"), atol=1e-9)
    assert targets[0, 1] == pytest.approx(1.5, abs=0.01)  # body y forward
    assert targets[0, 5] == pytest.approx(0.075, abs=1e-9)  # z up: left turn positive


def test_interpolated_ground_truth(tmp_path: Path) -> None:
    """Pose rows 40 ms off the scan stamps: interpolation recovers the motion within a chord."""
    spec = Synth(n_radar=5, pose_stamp_offset_us=40_000)
    frames = build_frames(BoreasSequence(write_sequence(tmp_path, spec)))
    targets = np.stack([f.target for f in frames])
    expected = _expected_targets(spec, "radar")
    np.testing.assert_allclose(targets[:, :3], expected[:, :3], atol=0.02)
    np.testing.assert_allclose(targets[:, 3:], expected[:, 3:], atol=1e-6)


def test_imu_per_frame_in_body_frame(seq: BoreasSequence) -> None:
    frames = build_frames(seq, DataConfig(imu_samples=16))
    f = frames[1]
    assert f.imu_resampled.shape == (16, 6)
    np.testing.assert_allclose(f.imu_resampled[:, :3], np.tile([-1.8, 0.0, GRAVITY_MPS2], (16, 1)),
                               atol=1e-9)
    np.testing.assert_allclose(f.imu_resampled[:, 3:], np.tile([0.0, 0.0, 0.3], (16, 1)), atol=1e-12)
    assert f.imu_raw.t_us[0] == f.t0_us and f.imu_raw.t_us[-1] == f.t1_us
    assert len(f.imu_raw) == 51  # 200 Hz samples incl. both ends


def test_cameras_are_the_closest_images(seq: BoreasSequence) -> None:
    frames = build_frames(seq)
    cam = seq.camera_stamps_us
    for f in frames:
        for path, t in ((f.camera_path0, f.t0_us), (f.camera_path1, f.t1_us)):
            assert int(path.stem) == cam[np.argmin(np.abs(cam - t))]
        assert f.camera_valid == (True, True) and not f.camera_gap
    strict = build_frames(seq, DataConfig(max_camera_offset_s=0.01))  # images are 20 ms off
    assert all(f.camera_valid == (False, False) and f.camera_path0 is None for f in strict)


def test_radar_gap_drops_the_spanning_frame(tmp_path: Path) -> None:
    seq = BoreasSequence(write_sequence(tmp_path, Synth(n_radar=8, drop_radar=(3,))))
    with pytest.warns(GapWarning, match=r"1 radar gap\(s\) .* 0\.500 s\); 1 frame\(s\) spanning"):
        frames = build_frames(seq)
    # scans 0,1,2,4,5,6,7 -> frames (0,1),(1,2) | (2,4) dropped | (4,5),(5,6),(6,7)
    assert [f.index for f in frames] == [0, 1, 3, 4, 5]
    assert [f.follows_gap for f in frames] == [True, False, True, False, False]
    lenient = build_frames(seq, DataConfig(max_gap_radar_s=0.6))
    assert len(lenient) == 6 and lenient[2].dt_s == 0.5


def test_imu_gap_flags_overlapping_frames(tmp_path: Path) -> None:
    gap = (T0_US + 600_000, T0_US + 700_000)  # inside frame 2 (0.5 s .. 0.75 s)
    seq = BoreasSequence(write_sequence(tmp_path, Synth(n_radar=6, imu_blackout_us=gap)))
    with pytest.warns(GapWarning, match=r"1 IMU gap\(s\).*1 frame\(s\) overlapping them flagged imu_gap"):
        frames = build_frames(seq)
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]  # kept for inference
    assert [f.imu_gap for f in frames] == [False, False, True, False, False]
    assert np.all(np.isfinite(frames[2].imu_resampled))
    # training windows never contain the flagged frame
    from hybrid.data.dataset import window_starts

    assert window_starts(frames, 2, 1) == [0, 3]


def test_camera_gap_invalidates_the_stamps_without_a_close_image(tmp_path: Path) -> None:
    blackout = (T0_US + 450_000, T0_US + 900_000)  # images at 0.48 .. 0.88 s missing
    seq = BoreasSequence(write_sequence(tmp_path, Synth(n_radar=6, camera_blackout_us=blackout)))
    with pytest.warns(GapWarning, match=r"1 camera gap\(s\)"):
        frames = build_frames(seq)
    assert len(frames) == 5  # camera gaps never drop frames
    gap_frames = [f.index for f in frames if f.camera_gap]
    assert gap_frames == [1, 2, 3]  # frames overlapping the 0.38 .. 0.98 s gap
    # per radar stamp: 0.25 s (image at 0.28 s) and 1.0 s (0.98 s) have an image within 0.1 s,
    # 0.5 s and 0.75 s do not; a shared stamp has one flag in both its frames
    assert [f.camera_valid for f in frames] == [(True, True), (True, False), (False, False),
                                                (False, True), (True, True)]


def test_camera_for_stamp_rule() -> None:
    cams = np.array([100, 200, 300], np.int64) * 1000  # µs
    assert camera_for_stamp(cams, 240_000, 0.1) == 1
    assert camera_for_stamp(cams, 250_000, 0.1) == 1  # a tie goes to the earlier image
    assert camera_for_stamp(cams, 260_000, 0.1) == 2
    assert camera_for_stamp(cams, 401_000, 0.1) is None  # 101 ms from the closest
    assert camera_for_stamp(np.zeros(0, np.int64), 0, 0.1) is None


def test_without_camera_every_frame_is_camera_invalid(tmp_path: Path) -> None:
    seq = BoreasSequence(write_sequence(tmp_path, Synth(n_radar=4, with_camera=False)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an absent camera is not a gap
        frames = build_frames(seq)
    assert len(frames) == 3
    assert all(f.camera_valid == (False, False) and f.camera_path1 is None for f in frames)


def test_single_scan_gives_no_frames(tmp_path: Path) -> None:
    assert build_frames(BoreasSequence(write_sequence(tmp_path, Synth(n_radar=1)))) == []


def test_without_radar_poses_frames_have_no_target(tmp_path: Path) -> None:
    path = write_sequence(tmp_path, Synth(n_radar=3))
    (path / "applanix" / "radar_poses.csv").unlink()
    frames = build_frames(BoreasSequence(path))
    assert len(frames) == 2  # ground truth is for labels only
    assert not any(f.has_target for f in frames)
    assert np.all(np.isnan(frames[0].target)) and np.all(np.isnan(frames[0].T_rel_gt))
    from hybrid.data.dataset import window_starts

    assert window_starts(frames, 1, 1) == []  # nothing to train on


def test_frames_outside_the_ground_truth_span_are_kept_without_target(tmp_path: Path) -> None:
    path = write_sequence(tmp_path, Synth(n_radar=6))
    gt = path / "applanix" / "radar_poses.csv"
    t3 = int(BoreasSequence(path).radar_stamps_us[3])
    header, *rows = gt.read_text().splitlines()
    # radar stamps 4 and 5 lose their pose (the stamp is the first column)
    kept = [r for r in rows if int(r.split(",")[0]) <= t3]
    gt.write_text("\n".join([header, *kept]) + "\n")
    frames = build_frames(BoreasSequence(path))
    assert len(frames) == 5
    assert [f.has_target for f in frames] == [True, True, True, False, False]
    from hybrid.data.dataset import window_starts

    assert window_starts(frames, 2, 1) == [0, 1]


def test_find_gaps() -> None:
    t = np.array([0, 100, 200, 900, 1000, 3000]) * 1000
    assert find_gaps(t, 0.5) == [(200_000, 0.7), (1_000_000, 2.0)]
    assert find_gaps(t[:1], 0.5) == []


def test_real_boreas_radar_poses(tmp_path: Path, boreas_demo: Path) -> None:
    """Real radar_poses.csv (19-digit ns stamps) with radar files named by their µs stamps: the
    pose rows are used exactly, and the relative poses match the file's own poses."""
    real = boreas_demo / "gt" / "boreas-2021-08-05-13-34" / "applanix" / "radar_poses.csv"
    table = read_pose_csv(real)
    # 12 scans from the middle of the drive (vehicle moving)
    k0 = len(table) // 2
    stamps = table.t_us[k0:k0 + 12]
    path = write_sequence(tmp_path, Synth(name="boreas-2021-08-05-13-34", n_radar=2,
                                          with_camera=False, with_metadata=False))
    for p in (path / "radar").iterdir():
        p.unlink()
    scan_png = write_sequence(tmp_path / "donor", Synth(n_radar=1, with_camera=False)) / "radar"
    donor = next(scan_png.iterdir())
    for t in stamps:
        shutil.copy(donor, path / "radar" / f"{int(t)}.png")
    shutil.copy(real, path / "applanix" / "radar_poses.csv")
    # IMU spanning the scans (at rest: gravity only; the content is irrelevant here but must be
    # a plausible accelerometer's)
    from hybrid.constants import GRAVITY_MPS2
    from hybrid.data.calib import read_calibration
    from hybrid.data.imu import ImuFrame, from_body

    imu_t = np.arange(stamps[0] - 10_000, stamps[-1] + 10_000, 5_000)
    rest = ImuData(imu_t, np.zeros((len(imu_t), 3)), np.tile([0.0, 0.0, GRAVITY_MPS2], (len(imu_t), 1)),
                   ImuFrame.APPLANIX)
    write_imu_csv(path / "applanix" / "imu_raw.csv", from_body(rest, read_calibration(path / "calib")))
    seq = BoreasSequence(path)
    assert seq.range_res_m == 0.0596  # Boreas date rule, no metadata
    frames = build_frames(seq)
    assert len(frames) == 11
    for k, f in enumerate(frames):
        expected = relative(table.T_enu_sensor[k0 + k], table.T_enu_sensor[k0 + k + 1])
        np.testing.assert_array_equal(f.T_rel_gt, expected)
    targets = np.stack([f.target for f in frames])
    # radar frame x forward: the car moves along +x, little sideways
    assert np.all(targets[:, 0] > 0.5) and np.all(np.abs(targets[:, 1]) < 0.2 * targets[:, 0])
