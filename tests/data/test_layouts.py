"""Readers of real radar layouts (hybrid/data/layouts): the real pieces in ../shared/real-radar
(skipped where absent) with their numbers, and small synthetic folders for each malformed case."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from hybrid.cli import main
from hybrid.data.layouts import detect_layout, open_recording
from hybrid.data.layouts.base import average_bins
from hybrid.data.layouts.boreas import chirp_flags
from hybrid.data.layouts.oxford import ground_truth_pose, read_radar_odometry
from hybrid.data.radar import RadarScan, polar_to_cartesian
from hybrid.errors import DataError, SyncError
from hybrid.inspect import format_radar_folder, inspect_radar_folder
from real_radar import real

TWO_PI = 2.0 * np.pi
T0_US = 1_600_000_000_000_000  # 2020-09-13, before Boreas's bin change


def check_scans(rec, expect_bins: int) -> None:
    assert np.all(np.diff(rec.stamps_us) > 0)
    for i in range(len(rec)):
        scan = rec.load(i)
        assert scan.power.shape == (400, expect_bins)
        az = scan.azimuths_rad
        assert az.min() >= 0.0 and az.max() < TWO_PI
        assert np.all(np.diff(scan.azimuth_t_us) > 0)


# --- the real pieces --------------------------------------------------------------------------

def test_oxford_real() -> None:
    root = real("oxford-robotcar-tiny")
    rec = open_recording(root)
    assert (rec.layout, len(rec), rec.num_bins, rec.range_res_m) == ("oxford", 11, 3768, 0.0438)
    assert rec.stamps_us[0] == 1547131046353776 and rec.stamps_us[-1] == 1547131048845472
    assert rec.rate_hz == pytest.approx(4.0133, abs=1e-3)
    check_scans(rec, 3768)
    scan = rec.load(0)
    # the file stamp is the first azimuth's; the project's scan stamp is azimuth 199's
    assert scan.azimuth_t_us[0] == rec.stamps_us[0] and scan.t_us - rec.stamps_us[0] == 122515
    assert scan.range_offset_m == pytest.approx(0.0219)
    image = polar_to_cartesian(average_bins(scan, 11), 256, 0.5)
    assert 0.02 < float(image.mean()) < 0.2


def test_oxford_ground_truth_convention() -> None:
    """(x, y, yaw) of a row is the later scan's pose in the earlier scan's frame: a registration
    of the pair agrees with it within 0.3 m, and with its inverse not within 4 m."""
    from hybrid.baselines.radar_icp import register_scans

    rec = open_recording(real("oxford-robotcar-tiny"))
    gt = read_radar_odometry(rec.ground_truth)
    assert len(gt.source_us) == 2249
    G = ground_truth_pose(gt, int(rec.stamps_us[0]), int(rec.stamps_us[1]))
    assert G[0, 2] == pytest.approx(2.402550) and np.arctan2(G[1, 0], G[0, 0]) == pytest.approx(-0.011546)
    G2 = ground_truth_pose(gt, int(rec.stamps_us[0]), int(rec.stamps_us[2]))
    assert G2[0, 2] == pytest.approx(2.402550 + 2.286416, abs=0.01)
    T = register_scans(rec.load(0), rec.load(1))
    assert np.linalg.norm(T[:2, 3] - G[:2, 2]) < 0.3
    assert np.linalg.norm(T[:2, 3] - np.linalg.inv(G)[:2, 2]) > 4.0


def test_boreas_rt_real() -> None:
    rec = open_recording(real("boreas-rt-frame"))
    assert (rec.layout, len(rec), rec.num_bins, rec.range_res_m) == ("boreas", 1, 6848, 0.04381)
    assert "chirp" in rec.variant
    check_scans(rec, 6848)
    assert rec.load(0).valid.all()  # the alternating flag byte is the chirp, not validity
    flags = chirp_flags(rec.paths[0])
    assert flags is not None and np.all(flags[1:] != flags[:-1]) and int(flags.sum()) == 200 * 255


def test_mulran_real() -> None:
    rec = open_recording(real("mulran-frames"))
    assert (rec.layout, len(rec), rec.num_bins, rec.range_res_m) == ("mulran", 3, 3360, 0.0596)
    check_scans(rec, 3360)
    # frames 0, 1 and 10 at 4 Hz: the ns header stamps, floored to µs
    steps_s = np.diff(rec.stamps_us) * 1e-6
    assert steps_s == pytest.approx([0.25, 2.0], abs=0.01)
    assert rec.load(0).azimuth_t_us[0] == 1567410201563630


def test_radiate_real() -> None:
    root = real("radiate-tiny-foggy")
    rec = open_recording(root)
    assert (rec.layout, len(rec), rec.num_bins) == ("radiate", 18, 576)
    assert rec.range_res_m == pytest.approx(100.0 / 576)
    assert rec.stamps_us[0] == 1574859771744660
    assert rec.rate_hz == pytest.approx(4.06, abs=0.01)
    check_scans(rec, 576)
    scan = rec.load(0)
    image = cv2.imread(str(root / "Navtech_Polar" / "000001.png"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(scan.power, image.T)  # rows of the file are range bins


def test_inspect_cli_real(capsys) -> None:
    root = real("oxford-robotcar-tiny")
    assert main(["inspect", str(root)]) == 0
    out = capsys.readouterr().out
    assert "layout     oxford" in out and "3768 of 0.04380 m" in out and "4.01 Hz" in out
    report = inspect_radar_folder(root)
    assert report["scans"] == 11 and report["duration_s"] == pytest.approx(2.491696)
    assert "11 x 400" in format_radar_folder(report)


# --- synthetic folders --------------------------------------------------------------------------

def navtech_png(path: Path, bins: int, t0: int = T0_US, unit: str = "us", flag: int | list = 255,
                encoder_step: int = 14, az: int = 400, step: int = 625) -> Path:
    """A Navtech-row PNG: stamps (µs, or ns with ``unit='ns'``), encoder, flag byte, power."""
    scale = 1000 if unit == "ns" else 1
    img = np.zeros((az, 11 + bins), np.uint8)
    stamps = (t0 + np.arange(az, dtype=np.int64) * step) * scale
    img[:, :8] = stamps.astype("<i8").view(np.uint8).reshape(az, 8)
    img[:, 8:10] = (np.arange(az) * encoder_step).astype("<u2").view(np.uint8).reshape(az, 2)
    img[:, 10] = flag
    img[:, 11:] = np.random.default_rng(0).integers(0, 60, (az, bins), dtype=np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), img)
    return path


def oxford_folder(root: Path, n: int = 2, width_bins: int = 3768) -> Path:
    lines = []
    for i in range(n):
        t = T0_US + i * 250_000
        navtech_png(root / "radar" / f"{t}.png", width_bins, t0=t)
        lines.append(f"{t} 1")
    (root / "radar.timestamps").write_text("\n".join(lines) + "\n")
    return root


def radiate_folder(root: Path, n: int = 2) -> Path:
    (root / "Navtech_Polar").mkdir(parents=True)
    for i in range(n):
        cv2.imwrite(str(root / "Navtech_Polar" / f"{i + 1:06d}.png"), np.full((576, 400), 9, np.uint8))
    (root / "Navtech_Polar.txt").write_text(
        "".join(f"Frame: {i + 1:06d} Time: 1574859771.{250000000 * i + 1000:09d}\n" for i in range(n)))
    return root


def one_line_error(exc_info) -> str:
    msg = str(exc_info.value)
    assert "\n" not in msg
    return msg


def test_empty_folder_names_what_each_layout_misses(tmp_path: Path) -> None:
    with pytest.raises(DataError) as e:
        detect_layout(tmp_path)
    msg = one_line_error(e)
    assert "matches no radar layout" in msg and "radar.timestamps" in msg
    assert "Navtech_Polar.txt" in msg and "no radar PNGs" in msg


def test_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="radar folder not found"):
        detect_layout(tmp_path / "nope")


def test_cli_no_layout_exits_2_with_one_line(tmp_path: Path, capsys) -> None:
    assert main(["inspect", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "matches no radar layout" in err


def test_oxford_synthetic_reads(tmp_path: Path) -> None:
    rec = open_recording(oxford_folder(tmp_path, n=3))
    assert rec.layout == "oxford" and len(rec) == 3 and rec.rate_hz == pytest.approx(4.0)
    assert rec.load(2).t_us == T0_US + 500_000 + 199 * 625


def test_oxford_listed_scan_without_png(tmp_path: Path) -> None:
    root = oxford_folder(tmp_path)
    with open(root / "radar.timestamps", "a") as f:
        f.write(f"{T0_US + 900_000} 1\n")
    with pytest.raises(DataError) as e:
        open_recording(root)
    assert "radar.timestamps: stamp 1600000000900000 (entry 3) has no" in one_line_error(e)


def test_oxford_malformed_timestamps_line(tmp_path: Path) -> None:
    root = oxford_folder(tmp_path)
    (root / "radar.timestamps").write_text(f"{T0_US} 1\n12:34 x\n")
    with pytest.raises(DataError) as e:
        open_recording(root)
    assert "radar.timestamps:2: expected '<16-digit µs stamp> <chunk>'" in one_line_error(e)


def test_oxford_wrong_width(tmp_path: Path) -> None:
    root = oxford_folder(tmp_path, width_bins=3000)
    with pytest.raises(DataError) as e:
        detect_layout(root, "oxford")
    assert "not a oxford folder" in (msg := one_line_error(e)) and "Oxford has 3779" in msg


def test_oxford_stamps_out_of_order(tmp_path: Path) -> None:
    root = oxford_folder(tmp_path)
    (root / "radar.timestamps").write_text(f"{T0_US + 250_000} 1\n{T0_US} 1\n")
    with pytest.raises(SyncError, match="is not after"):
        open_recording(root)


def test_boreas_bin_size_from_bins_and_date(tmp_path: Path) -> None:
    navtech_png(tmp_path / "old" / "radar" / f"{T0_US}.png", 3360)
    late = 1_640_000_000_000_000  # 2021-12-20: after the bin change
    navtech_png(tmp_path / "new" / f"{late}.png", 3360, t0=late)
    navtech_png(tmp_path / "rt" / "scan.png", 6848, t0=late, flag=[0, 255] * 200)
    assert open_recording(tmp_path / "old").range_res_m == 0.0596
    assert open_recording(tmp_path / "new").range_res_m == 0.04381
    rt = open_recording(tmp_path / "rt")
    assert rt.range_res_m == 0.04381 and "chirp" in rt.variant and rt.load(0).valid.all()


def test_boreas_unknown_bin_count(tmp_path: Path) -> None:
    navtech_png(tmp_path / f"{T0_US}.png", 1000)
    with pytest.raises(DataError) as e:
        detect_layout(tmp_path, "boreas")
    assert "1000 bins is no Boreas bin count (3360, 6848)" in one_line_error(e)


def test_boreas_bad_flag_byte(tmp_path: Path) -> None:
    navtech_png(tmp_path / f"{T0_US}.png", 3360, flag=7)
    with pytest.raises(DataError) as e:
        open_recording(tmp_path).load(0)
    assert "azimuth row 0 has flag byte 7" in one_line_error(e)


def test_boreas_encoder_out_of_range(tmp_path: Path) -> None:
    navtech_png(tmp_path / f"{T0_US}.png", 3360, encoder_step=20)  # 399 * 20 >= 5600
    with pytest.raises(DataError) as e:
        open_recording(tmp_path).load(0)
    assert "has encoder count" in one_line_error(e) and "expected < 5600" in str(e.value)


def test_mixed_widths(tmp_path: Path) -> None:
    navtech_png(tmp_path / f"{T0_US}.png", 3360)
    navtech_png(tmp_path / f"{T0_US + 250_000}.png", 6848, t0=T0_US + 250_000)
    with pytest.raises(DataError) as e:
        detect_layout(tmp_path)
    assert "one recording has one bin count" in one_line_error(e)


def test_header_stamp_neither_unit(tmp_path: Path) -> None:
    navtech_png(tmp_path / "scan.png", 3360, t0=0, step=1)
    with pytest.raises(DataError) as e:
        detect_layout(tmp_path)
    assert "header stamps are neither µs nor ns" in one_line_error(e)


def test_mulran_synthetic_and_decreasing_stamps(tmp_path: Path) -> None:
    navtech_png(tmp_path / "000000.png", 3360, unit="ns")
    navtech_png(tmp_path / "000001.png", 3360, t0=T0_US + 250_000, unit="ns")
    rec = open_recording(tmp_path)
    assert rec.layout == "mulran" and rec.load(1).azimuth_t_us[0] == T0_US + 250_000
    navtech_png(tmp_path / "000002.png", 3360, t0=T0_US + 500_000, unit="ns", step=-625)
    with pytest.raises(SyncError) as e:
        open_recording(tmp_path).load(2)
    assert "azimuth row 1 stamp" in one_line_error(e) and "is not after row 0" in str(e.value)


def test_radiate_synthetic(tmp_path: Path) -> None:
    rec = open_recording(radiate_folder(tmp_path))
    scan = rec.load(1)
    assert scan.t_us == 1574859771250001 and scan.encoder[1] == 14 and scan.power.shape == (400, 576)
    assert np.all(np.diff(scan.azimuth_t_us) > 0)


def test_radiate_malformed_stamp_line(tmp_path: Path) -> None:
    root = radiate_folder(tmp_path)
    (root / "Navtech_Polar.txt").write_text("Frame 1 at 1574859771.2\n")
    with pytest.raises(DataError) as e:
        open_recording(root)
    assert "Navtech_Polar.txt:1: expected 'Frame: <n> Time: <seconds>'" in one_line_error(e)


def test_radiate_listed_frame_without_png(tmp_path: Path) -> None:
    root = radiate_folder(tmp_path)
    (root / "Navtech_Polar" / "000002.png").unlink()
    with pytest.raises(DataError) as e:
        open_recording(root)
    assert "Navtech_Polar.txt:2: frame 000002 has no" in one_line_error(e)


def test_ambiguous_folder_needs_layout(tmp_path: Path, capsys) -> None:
    root = radiate_folder(tmp_path)
    navtech_png(root / "radar" / f"{T0_US}.png", 3360)
    with pytest.raises(DataError) as e:
        detect_layout(root)
    assert "matches the layouts boreas and radiate; pass --layout" in one_line_error(e)
    assert main(["inspect", str(root), "--layout", "radiate"]) == 0
    assert "layout     radiate" in capsys.readouterr().out


def test_average_bins_keeps_mean_and_moves_offset() -> None:
    power = np.tile(np.arange(12, dtype=np.uint8) * 10, (4, 1))
    scan = RadarScan.from_azimuths(np.arange(4) * 625, np.arange(4) * 1400, power, 0.05)
    avg = average_bins(scan, 4)
    assert avg.power.shape == (4, 3) and list(avg.power[0]) == [15, 55, 95]
    assert avg.range_res_m == pytest.approx(0.2) and avg.range_offset_m == pytest.approx(-0.31 + 0.075)
    # bin B's centre is the mean range of the bins it averages
    assert avg.ranges_m[1] == pytest.approx(scan.ranges_m[4:8].mean())


def test_range_offset_moves_the_cartesian_return() -> None:
    """A return in bin 100 of 0.1 m lands at 100 * 0.1 + offset: 9.69 m with Boreas's -0.31 m,
    10.05 m with a bin-centre offset."""
    power = np.zeros((400, 200), np.uint8)
    power[:, 100] = 255
    args = (np.arange(400) * 625, np.arange(400) * 14, power, 0.1)
    res = 0.01
    for offset, expect_m in ((-0.31, 9.69), (0.05, 10.05)):
        scan = RadarScan.from_azimuths(*args)
        scan = RadarScan(scan.t_us, scan.azimuth_t_us, scan.encoder, scan.valid, scan.power, 0.1, offset)
        image = polar_to_cartesian(scan, 2400, res)
        row = image[:1200, 1200]  # straight ahead, from the far edge down to the centre
        peak_m = (1200 - 0.5 - float(np.argmax(row))) * res
        assert peak_m == pytest.approx(expect_m, abs=0.011)


def test_a_recording_is_a_message_source_of_its_scans(tmp_path):
    from hybrid.sources.layout import LayoutSource

    folder = real("radiate-tiny-foggy")
    source = LayoutSource(folder)
    msgs = list(source)
    rec = source.recording
    assert [m.kind for m in msgs] == ["radar"] * len(rec) and source.radar_skipped == 0
    assert [m.t_us for m in msgs] == [int(t) for t in rec.stamps_us]
    np.testing.assert_array_equal(msgs[3].scan.power, rec.load(3).power)
    with pytest.raises(DataError):
        LayoutSource(tmp_path)  # matches no layout: the layouts' one line


def test_the_command_line_offers_every_layout():
    from hybrid.cli.args import LAYOUT_CHOICES
    from hybrid.data.layouts import LAYOUTS

    assert LAYOUT_CHOICES == tuple(LAYOUTS)
