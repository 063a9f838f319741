"""ROS bags in and out (rosbags): round trips through ROS 1, ROS 2 sqlite3 and mcap bags, the
streaming source, Odometry output in ROS covariance order, foreign topics and bad bags."""
from __future__ import annotations

import filecmp
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from hybrid.data.gnss import read_gnss_csv  # noqa: E402
from hybrid.data.sequence import BoreasSequence  # noqa: E402
from hybrid.errors import DataError  # noqa: E402
from hybrid.geometry import make_pose, rot_z  # noqa: E402
from hybrid.ros import messages as m  # noqa: E402
from hybrid.ros.bag import (BagSource, OdometryBagWriter, export_bag, import_bag, is_bag,  # noqa: E402
                            read_odometry_bag)
from hybrid.ros.config import RosConfig  # noqa: E402


@pytest.fixture(scope="module")
def sequence(tmp_path_factory) -> Path:
    from hybrid.sim.writer import simulate_sequence
    from tiny import tiny_sim_config

    return simulate_sequence(tmp_path_factory.mktemp("rosseq"), "procedural:12", "rain", 4,
                             tiny_sim_config())


def _same_folder(a: Path, b: Path) -> None:
    """Every file byte-identical, except gnss.csv (through latitude/longitude: < 1e-6 m)."""
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files_a == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for rel in files_a:
        if rel == Path("applanix/gnss.csv"):
            ga, gb = read_gnss_csv(a / rel), read_gnss_csv(b / rel)
            np.testing.assert_array_equal(ga.t_us, gb.t_us)
            np.testing.assert_allclose(ga.pos_enu, gb.pos_enu, rtol=0, atol=1e-6)
            np.testing.assert_array_equal(ga.sigma_enu_m, gb.sigma_enu_m)
        else:
            assert filecmp.cmp(a / rel, b / rel, shallow=False), rel


@pytest.mark.parametrize("out_name, storage", [("seq.bag", None), ("seq_db3", "sqlite3"),
                                               ("seq_mcap", "mcap")])
def test_export_import_round_trip(sequence, tmp_path, out_name, storage):
    bag = export_bag(sequence, tmp_path / out_name, storage=storage)
    assert is_bag(bag) and not is_bag(sequence)
    if storage is not None:
        assert (bag / f"{bag.name}.{'db3' if storage == 'sqlite3' else 'mcap'}").is_file()
    back = import_bag(bag, tmp_path / "imported")
    assert back.name == sequence.name
    _same_folder(sequence, back)


def test_compressed_camera_round_trip(sequence, tmp_path):
    bag = export_bag(sequence, tmp_path / "c.bag", RosConfig(camera_compressed=True))
    back = import_bag(bag, tmp_path / "imported")
    _same_folder(sequence, back)


def test_existing_target_is_refused(sequence, tmp_path):
    export_bag(sequence, tmp_path / "a.bag")
    with pytest.raises(DataError, match=r"a\.bag: already exists"):
        export_bag(sequence, tmp_path / "a.bag")


def test_bag_source_yields_the_folder_messages(sequence, tmp_path):
    """The streaming source gives what the folder reader gives, in time order."""
    bag = export_bag(sequence, tmp_path / "s.bag")
    seq = BoreasSequence(sequence)
    src = BagSource(bag)
    assert src.range_res_m == seq.range_res_m
    np.testing.assert_array_equal(src.calibration.T_applanix_imu, seq.calib.T_applanix_imu)
    msgs = list(src)
    by_kind = {k: [x for x in msgs if x.kind == k] for k in ("imu", "radar", "camera", "gnss")}
    body = seq.imu_body()
    np.testing.assert_array_equal([x.t_us for x in by_kind["imu"]], body.t_us)
    np.testing.assert_allclose(np.stack([x.omega_b for x in by_kind["imu"]]), body.omega, atol=1e-12)
    np.testing.assert_allclose(np.stack([x.acc_b for x in by_kind["imu"]]), body.acc, atol=1e-12)
    assert [x.t_us for x in by_kind["radar"]] == list(seq.radar_stamps_us)
    for i, x in enumerate(by_kind["radar"]):
        ref = seq.load_radar(i)
        np.testing.assert_array_equal(x.scan.power, ref.power)
        np.testing.assert_array_equal(x.scan.azimuth_t_us, ref.azimuth_t_us)
        assert x.scan.range_res_m == ref.range_res_m
    assert [x.t_us for x in by_kind["camera"]] == list(seq.camera_stamps_us)
    h, w = by_kind["camera"][0].rgb.shape[:2]
    np.testing.assert_array_equal(by_kind["camera"][3].rgb, seq.load_camera(3, h, w))
    gnss = seq.gnss()
    np.testing.assert_allclose(np.stack([x.pos_enu for x in by_kind["gnss"]]), gnss.pos_enu, atol=1e-6)
    stamps = [x.t_us for x in msgs]
    assert stamps == sorted(stamps)


def test_foreign_topics_and_calibration_from_a_folder(sequence, tmp_path):
    ros = RosConfig(imu_topic="/rig/imu", camera_topic="/rig/cam", radar_topic="/rig/navtech",
                    gnss_topic="/rig/fix", files_topic="/rig/files")
    bag = export_bag(sequence, tmp_path / "rig.bag", ros)
    with pytest.raises(DataError, match=r"no radar topic /radar/polar"):
        import_bag(bag, tmp_path / "x")
    back = import_bag(bag, tmp_path / "y", ros)
    _same_folder(sequence, back)


def test_bag_without_calibration_needs_calib_dir(sequence, tmp_path):
    src = tmp_path / "nocalib"
    import shutil
    shutil.copytree(sequence, src / sequence.name)
    for f in (src / sequence.name / "calib").iterdir():
        f.unlink()
    (src / sequence.name / "calib").rmdir()
    (src / sequence.name / "calib").mkdir()
    bag = export_bag(src / sequence.name, tmp_path / "n.bag")
    with pytest.raises(DataError, match=r"carries no calibration.*--calib DIR"):
        import_bag(bag, tmp_path / "x")
    back = import_bag(bag, tmp_path / "y", calib_dir=sequence / "calib")
    _same_folder(sequence, back)


def test_wrong_topic_type_and_missing_bag(sequence, tmp_path):
    bag = export_bag(sequence, tmp_path / "t.bag")
    with pytest.raises(DataError, match=r"topic /imu/data has type sensor_msgs/msg/Imu, expected "
                                         r"sensor_msgs/msg/Image"):
        import_bag(bag, tmp_path / "x", RosConfig(radar_topic="/imu/data", imu_topic="/other"))
    with pytest.raises(DataError, match=r"gone\.bag: bag not found"):
        import_bag(tmp_path / "gone.bag", tmp_path / "x")


def test_odometry_covariance_in_ros_order(tmp_path):
    """Body-frame [rot, trans] variances 1..6 of a car turned 90 deg left: ROS order is
    [x y z rx ry rz] about the world axes, where body x is world y."""
    T_w_b = make_pose(rot_z(np.pi / 2), np.array([1.0, 2.0, 3.0]))
    cov = np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    ros_cov = m.ros_pose_covariance(T_w_b, cov)
    np.testing.assert_allclose(np.diag(ros_cov), [5.0, 4.0, 6.0, 2.0, 1.0, 3.0], atol=1e-12)
    with OdometryBagWriter(tmp_path / "odom.bag") as bag:
        bag.write(1_600_000_000_000_000, T_w_b, cov)
        bag.write(1_600_000_000_250_000, T_w_b, np.full((6, 6), np.nan))
    t, T, C = read_odometry_bag(tmp_path / "odom.bag")
    np.testing.assert_array_equal(t, [1_600_000_000_000_000, 1_600_000_000_250_000])
    np.testing.assert_allclose(T[0], T_w_b, atol=1e-12)
    np.testing.assert_allclose(C[0], ros_cov, atol=1e-12)
    assert (C[1] == -1.0).all()  # not computed


def test_image_encodings():
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    rgb = np.random.default_rng(0).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    msg = m.image_message(store, 10, rgb, "camera")
    np.testing.assert_array_equal(m.rgb_from_message(msg, m.IMAGE_TYPE), rgb)
    bgr = replace(msg, encoding="bgr8", data=rgb[..., ::-1].copy().reshape(-1))
    np.testing.assert_array_equal(m.rgb_from_message(bgr, m.IMAGE_TYPE), rgb)
    mono = replace(msg, encoding="mono8", step=7, data=rgb[..., 0].copy().reshape(-1))
    np.testing.assert_array_equal(m.rgb_from_message(mono, m.IMAGE_TYPE), np.repeat(rgb[..., :1], 3, 2))
    with pytest.raises(DataError, match=r"encoding 'yuv422'"):
        m.rgb_from_message(replace(msg, encoding="yuv422"), m.IMAGE_TYPE)
    with pytest.raises(DataError, match=r"do not hold 5x7 rgb8"):
        m.rgb_from_message(replace(msg, data=msg.data[:-1]), m.IMAGE_TYPE)


def test_utm_reference_values_and_round_trip():
    from hybrid.ros.utm import from_utm, to_utm

    # On the central meridian: easting 500 km, northing k0 x meridian arc (45 deg: 4984944.378 m).
    e, n = to_utm(45.0, -81.0, 17)
    assert e[0] == pytest.approx(500_000.0, abs=1e-9)
    assert n[0] == pytest.approx(0.9996 * 4_984_944.378, abs=1e-3)
    rng = np.random.default_rng(2)
    E, N = rng.uniform(3e5, 7e5, 500), rng.uniform(4.6e6, 5.0e6, 500)
    lat, lon = from_utm(E, N, 17)
    E2, N2 = to_utm(lat, lon, 17)
    np.testing.assert_allclose(E2, E, rtol=0, atol=1e-6)
    np.testing.assert_allclose(N2, N, rtol=0, atol=1e-6)
    lat_s, lon_s = from_utm([500_000.0], [10_000_000.0], 17, north=False)
    assert lat_s[0] == pytest.approx(0.0, abs=1e-12) and lon_s[0] == pytest.approx(-81.0)
