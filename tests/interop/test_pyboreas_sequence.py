"""The Boreas devkit (asrl-pyboreas 2.0.0) opens a simulated sequence as it opens a real drive.

Everything the devkit reports (``pyboreas.data.sequence.Sequence``: every radar frame, every
camera frame, the poses it attaches to them, the calibration) is compared with the project's
reader on the same folder.
"""
from __future__ import annotations

import numpy as np
import pytest

from hybrid.constants import RADAR_MIN_RANGE_M, RADAR_RANGE_BINS, RADAR_RANGE_RES_M
from hybrid.data.calib import read_calibration
from hybrid.data.camera import read_camera_png
from hybrid.data.sequence import BoreasSequence


@pytest.fixture(scope="module")
def devkit(tools, navtech_sequence, tmp_path_factory):
    out = tmp_path_factory.mktemp("probe") / "devkit.npz"
    tools.probe("sequence", str(navtech_sequence.parent), navtech_sequence.name, str(out))
    with np.load(out) as npz:
        return dict(npz)


@pytest.fixture(scope="module")
def seq(navtech_sequence):
    return BoreasSequence(navtech_sequence)


def test_devkit_loads_every_radar_frame(devkit, seq):
    n = len(seq.radar_stamps_us)
    assert n == len(list((seq.root / "radar").glob("*.png"))) > 40
    np.testing.assert_array_equal(devkit["radar_t"], seq.radar_stamps_us)
    assert (devkit["radar_shape"] == [400, RADAR_RANGE_BINS]).all()
    for i in range(n):
        scan = seq.load_radar(i)
        np.testing.assert_array_equal(devkit["radar_az_t"][i], scan.azimuth_t_us)
        np.testing.assert_allclose(devkit["radar_az"][i], scan.azimuths_rad, atol=1e-6)
        # pyboreas zeroes the bins nearer than 2.5 m and scales power to [0, 1].
        power = scan.power.astype(np.float64) / 255.0
        power[:, :int(round(RADAR_MIN_RANGE_M / scan.range_res_m))] = 0.0
        assert devkit["radar_sum"][i] == pytest.approx(power.sum(), rel=1e-6)
        np.testing.assert_array_equal(devkit["radar_peak"][i], np.argmax(power, axis=1))


def test_devkit_ranges_are_right_for_the_navtech_preset(devkit, seq):
    """The devkit takes the bin size from the stamp date (0.0596 m before 2021-09-21); with the
    navtech preset it is the simulator's, so every return is where the simulator put it."""
    assert seq.metadata["radar"]["range_res_m"] == RADAR_RANGE_RES_M == seq.range_res_m
    np.testing.assert_array_equal(devkit["radar_res"], RADAR_RANGE_RES_M)
    # Range of the strongest return of every azimuth of every frame: pyboreas puts bin u at
    # (u + 0.5) res (radar_polar_to_cartesian); the project at u res + offset
    # (RadarScan.ranges_m). The two conventions differ by a fixed 0.34 m, never by a factor.
    ranges_ours = np.stack([seq.load_radar(i).ranges_m[devkit["radar_peak"][i]]
                            for i in range(len(devkit["radar_t"]))])
    ranges_devkit = (devkit["radar_peak"] + 0.5) * devkit["radar_res"][:, None]
    far = ranges_ours > 10.0
    assert far.mean() > 0.5
    np.testing.assert_allclose(ranges_devkit[far], ranges_ours[far], atol=0.35)
    np.testing.assert_allclose(ranges_devkit[far] / ranges_ours[far], 1.0, atol=0.035)


def test_devkit_first_polar_is_our_power(devkit, seq):
    scan = seq.load_radar(0)
    expected = scan.power.astype(np.float32) / 255.0
    expected[:, :int(round(RADAR_MIN_RANGE_M / scan.range_res_m))] = 0.0
    np.testing.assert_array_equal(devkit["first_polar"], expected)


def test_devkit_camera_frames_and_images(devkit, seq):
    np.testing.assert_array_equal(devkit["cam_t"], seq.camera_stamps_us)
    assert len(devkit["cam_t"]) == len(list((seq.root / "camera").glob("*.png")))
    h, w = devkit["first_img"].shape[:2]
    assert (devkit["cam_shape"] == [h, w, 3]).all()
    np.testing.assert_array_equal(devkit["first_img"], read_camera_png(seq.camera_path(0), h, w))


@pytest.mark.parametrize("sensor, key", [("radar", "radar_T"), ("camera", "cam_T")])
def test_devkit_poses_are_our_ground_truth(devkit, seq, sensor, key):
    ours = seq.poses(sensor)
    stamps = devkit["radar_t"] if sensor == "radar" else devkit["cam_t"]
    np.testing.assert_array_equal(ours.t_us, stamps)
    T = devkit[key]
    np.testing.assert_allclose(T[:, :3, :3], ours.T_enu_sensor[:, :3, :3], atol=1e-9)
    np.testing.assert_allclose(T[:, :3, 3], ours.T_enu_sensor[:, :3, 3], atol=1e-6)


def test_devkit_calibration_is_ours(devkit, seq):
    calib = read_calibration(seq.root / "calib")
    np.testing.assert_allclose(devkit["T_applanix_lidar"], calib.T_applanix_lidar, atol=1e-9)
    np.testing.assert_allclose(devkit["T_radar_lidar"], calib.T_radar_lidar, atol=1e-9)
    np.testing.assert_allclose(devkit["T_camera_lidar"], calib.T_camera_lidar, atol=1e-9)
    np.testing.assert_allclose(np.asarray(devkit["P0"])[:3, :4], calib.P_camera[:3, :4], atol=1e-9)
