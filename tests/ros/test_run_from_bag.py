"""``hybrid run-sequence BAG`` reads the bag in place and gives the same estimate and metrics as
the folder the bag was exported from; ``--odometry-bag`` writes that estimate as
nav_msgs/Odometry."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from hybrid.cli import main  # noqa: E402
from hybrid.data.calib import read_calibration  # noqa: E402
from hybrid.geometry import inverse  # noqa: E402
from hybrid.ros.bag import read_odometry_bag  # noqa: E402
from hybrid.trajectory import read_tum  # noqa: E402

TIMING_KEYS = {"checkpoint", "network_ms_per_frame", "graph_ms_per_frame"}


@pytest.fixture(scope="module")
def sequence(tmp_path_factory) -> Path:
    from hybrid.sim.writer import simulate_sequence
    from tiny import tiny_sim_config

    return simulate_sequence(tmp_path_factory.mktemp("runbag"), "procedural:20", "fog", 8,
                             tiny_sim_config())


def _strip(d):
    if isinstance(d, dict):
        return {k: _strip(v) for k, v in d.items() if k not in TIMING_KEYS}
    return d


@pytest.mark.slow
def test_run_sequence_from_a_bag_equals_the_folder(sequence, tmp_path):
    bag = tmp_path / "drive_mcap"
    assert main(["-q", "export-bag", str(sequence), str(bag), "--storage", "mcap"]) == 0
    assert main(["-q", "run-sequence", str(sequence), "--out", str(tmp_path / "folder"),
                 "--device", "cpu"]) == 0
    assert main(["-q", "run-sequence", str(bag), "--out", str(tmp_path / "bag"), "--device", "cpu",
                 "--odometry-bag", str(tmp_path / "odom.bag")]) == 0
    # the bag is read in place: the two runs write the same files, nothing is written beside the bag
    tree = lambda d: sorted(p.relative_to(d) for p in d.rglob("*"))  # noqa: E731
    assert tree(tmp_path / "folder") == tree(tmp_path / "bag")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "drive_mcap", "folder", "odom.bag"]
    folder_traj, bag_traj = tmp_path / "folder" / "trajectories", tmp_path / "bag" / "trajectories"
    names = sorted(p.relative_to(folder_traj) for p in folder_traj.rglob("*") if p.is_file())
    assert names and names == sorted(p.relative_to(bag_traj) for p in bag_traj.rglob("*") if p.is_file())
    for rel in names:
        assert (folder_traj / rel).read_bytes() == (bag_traj / rel).read_bytes(), rel
    metrics = [json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("folder", "bag")]
    assert _strip(metrics[0]) == _strip(metrics[1])

    t, T_w_b, cov_ros = read_odometry_bag(tmp_path / "odom.bag")
    tum = next(p for p in (bag_traj / "smoothed_radar.tum", bag_traj / "smoothed.tum") if p.is_file())
    radar = read_tum(tum)
    T_ar = read_calibration(sequence / "calib").T_applanix_radar
    assert len(t) == len(radar.t_us)
    np.testing.assert_allclose(T_w_b, radar.T_world_sensor @ inverse(T_ar), atol=1e-9)
    rows = np.loadtxt(bag_traj / "smoothed_cov.csv", delimiter=",", skiprows=1, ndmin=2)
    # ROS order puts the position block first: its trace is the body translation block's trace.
    np.testing.assert_allclose(np.trace(cov_ros[:, :3, :3], axis1=1, axis2=2),
                               np.trace(rows[:, 1:].reshape(-1, 6, 6)[:, 3:, 3:], axis1=1, axis2=2),
                               rtol=1e-9)


def test_cli_errors_are_one_line(sequence, tmp_path, capsys):
    bag = tmp_path / "x.bag"
    assert main(["-q", "export-bag", str(sequence), str(bag)]) == 0
    capsys.readouterr()
    assert main(["-q", "export-bag", str(sequence), str(bag)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"hybrid export-bag: error: {bag}: already exists (a bag is never overwritten)"]
    assert main(["-q", "run-sequence", str(bag), "--out", str(tmp_path / "o"),
                 "--set", "ros.radar_topic=/nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no radar topic /nope" in err[0]
