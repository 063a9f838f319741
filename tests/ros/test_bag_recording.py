"""A bag read in place (:class:`hybrid.ros.bag.BagRecording`) reads as the folder it was exported
from: stamps, IMU, GNSS, ground truth, calibration, scans and images; what it lacks is named in
one line; a carried file's errors name the bag and the file."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from hybrid.data.fileio import CarriedPath  # noqa: E402
from hybrid.data.frames import build_frames  # noqa: E402
from hybrid.data.poses import read_pose_csv  # noqa: E402
from hybrid.data.sequence import BoreasSequence  # noqa: E402
from hybrid.errors import DataError  # noqa: E402
from hybrid.metrics import load_ground_truth  # noqa: E402
from hybrid.ros.bag import BagRecording, export_bag  # noqa: E402


@pytest.fixture(scope="module")
def sequence(tmp_path_factory) -> Path:
    from hybrid.sim.writer import simulate_sequence
    from tiny import tiny_sim_config

    return simulate_sequence(tmp_path_factory.mktemp("recseq"), "procedural:12", "snow", 6,
                             tiny_sim_config())


@pytest.fixture(scope="module")
def bag(sequence, tmp_path_factory) -> Path:
    return export_bag(sequence, tmp_path_factory.mktemp("recbag") / "drive_mcap", storage="mcap")


def test_the_recording_reads_as_the_folder(sequence, bag):
    folder, rec = BoreasSequence(sequence), BagRecording(bag)
    try:
        assert (rec.name, rec.weather, rec.range_res_m) == (folder.name, folder.weather, folder.range_res_m)
        np.testing.assert_array_equal(rec.radar_stamps_us, folder.radar_stamps_us)
        np.testing.assert_array_equal(rec.camera_stamps_us, folder.camera_stamps_us)
        a, b = rec.imu_body(), folder.imu_body()
        np.testing.assert_array_equal(a.t_us, b.t_us)
        np.testing.assert_array_equal(a.omega, b.omega)
        np.testing.assert_array_equal(a.acc, b.acc)
        np.testing.assert_allclose(rec.gnss().pos_enu, folder.gnss().pos_enu, atol=1e-6)
        np.testing.assert_array_equal(rec.calib.T_applanix_radar, folder.calib.T_applanix_radar)
        np.testing.assert_array_equal(rec.poses("radar").T_enu_sensor, folder.poses("radar").T_enu_sensor)
        for protocol in ("2d", "3d"):
            np.testing.assert_array_equal(load_ground_truth(rec.root, protocol).T_world_sensor,
                                          load_ground_truth(sequence, protocol).T_world_sensor)
        targets = [f.target for f in build_frames(rec)]
        np.testing.assert_array_equal(targets, [f.target for f in build_frames(folder)])
        for i in (0, 3, 1):  # forward, then back (the reader restarts)
            np.testing.assert_array_equal(rec.load_radar(i).power, folder.load_radar(i).power)
            np.testing.assert_array_equal(rec.load_camera(i), folder.load_camera(i))
    finally:
        rec.close()


def test_a_bag_without_calibration_is_named_once(sequence, tmp_path):
    src = tmp_path / "nocalib" / sequence.name
    shutil.copytree(sequence, src)
    shutil.rmtree(src / "calib")
    (src / "calib").mkdir()
    bag = export_bag(src, tmp_path / "n.bag")
    with pytest.raises(DataError, match=r"n\.bag: the bag carries no calibration.*--calib DIR"):
        BagRecording(bag)
    rec = BagRecording(bag, calib_dir=sequence / "calib")
    assert rec.calib.T_applanix_radar.shape == (4, 4)
    rec.close()


def test_a_carried_file_is_named_by_bag_and_path():
    texts = {"applanix/radar_poses.csv": "GPSTime,wrong\n"}
    root = CarriedPath("drive.bag", texts)
    assert (root / "applanix").is_dir() and not (root / "calib").is_dir()
    assert (root / "applanix" / "radar_poses.csv").is_file()
    with pytest.raises(DataError, match=r"^drive\.bag\[applanix/radar_poses\.csv\]:1: wrong header"):
        read_pose_csv(root / "applanix" / "radar_poses.csv")
    with pytest.raises(DataError, match=r"drive\.bag\[applanix/lidar_poses\.csv\]: pose CSV not found"):
        read_pose_csv(root / "applanix" / "lidar_poses.csv")


def test_implausible_imu_in_a_bag_is_refused_by_both_readers(sequence, tmp_path):
    import hostile
    from hybrid.ros.bag import BagSource

    src = tmp_path / "g" / sequence.name
    shutil.copytree(sequence, src)
    hostile.acc_in_g(src)
    bag = export_bag(src, tmp_path / "g.bag")
    for read in (BagRecording, BagSource):
        with pytest.raises(DataError, match=r"g\.bag \(/.*\): mean specific force .* looks like g"):
            read(bag)
