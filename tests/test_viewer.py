"""Rerun recordings: written by run-sequence, read back with rerun's own chunk reader."""
from __future__ import annotations

import json
import sys
from collections import defaultdict

import numpy as np
import pytest

from hybrid.errors import ConfigError
from hybrid.viewer import (RadarFrameRecord, TrajectoryRecord, inlier_mask, metres_to_pixels,
                           require_rerun, write_recording)


def _read_back(path):
    """``{entity: (rows, [record batches], static)}`` of an .rrd file, via ``rerun.chunk``."""
    from rerun.chunk import RrdReader

    entities: dict[str, list] = defaultdict(lambda: [0, [], False])
    for chunk in RrdReader(path).stream():
        e = entities[chunk.entity_path]
        e[0] += chunk.num_rows
        e[1].append(chunk.to_record_batch())
        e[2] = e[2] or chunk.is_static
    return entities


def _column(batches, name):
    return [v for b in batches if name in b.schema.names for v in b.column(name).to_pylist()]


def test_metres_to_pixels_follows_the_cartesian_convention():
    # P = 4 at 2 m/px: pixel (row 0, col 0) centre is x = (2 - 0.5 - 0) 2 = 3 m, y = -3 m
    np.testing.assert_allclose(metres_to_pixels(np.array([[3.0, -3.0], [0.0, 0.0]]), 4, 2.0),
                               [[0.0, 0.0], [1.5, 1.5]])


def test_inlier_mask_uses_the_svd_pose():
    rng = np.random.default_rng(0)
    pseudo = rng.uniform(-20, 20, (10, 2))
    tx, ty, yaw = 1.5, -0.2, 0.1
    c, s = np.cos(yaw), np.sin(yaw)
    kp = pseudo @ np.array([[c, -s], [s, c]]).T + [tx, ty]  # kp = T_k_k1 pseudo
    kp[:3] += 3.0  # three wrong matches
    np.testing.assert_array_equal(inlier_mask(kp, pseudo, np.array([tx, ty, yaw])),
                                  [False] * 3 + [True] * 7)


def test_trajectory_record_checks_shapes():
    with pytest.raises(ValueError, match=r"positions_m must be \(3, 3\)"):
        TrajectoryRecord(np.arange(3), np.zeros((2, 3)))


def test_missing_rerun_is_one_config_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)
    with pytest.raises(ConfigError, match="pip install"):
        require_rerun()


def test_cli_without_rerun_is_one_line_exit_2(monkeypatch, tmp_path, capsys):
    from hybrid.cli import main

    monkeypatch.setitem(sys.modules, "rerun", None)
    code = main(["run-sequence", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o"),
                 "--rerun", str(tmp_path / "x.rrd")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "rerun-sdk" in err[0]
    assert not (tmp_path / "o").exists()  # checked before any work


def test_write_recording_round_trip(tmp_path):
    pytest.importorskip("rerun")
    P, res = 16, 1.0
    kp = np.array([[2.0, 1.0], [4.0, -3.0], [-5.0, 0.0]])
    pseudo = kp - [1.0, 0.0]  # the sensor moved 1 m forward: kp = pseudo + (1, 0)
    pseudo[2] += 4.0  # one outlier
    frames = [RadarFrameRecord(t_us=1_000_000 + 250_000 * i, cart_image=np.full((P, P), 0.5),
                               cart_res_m=res, keypoints_m=kp, pseudo_m=pseudo,
                               pose_xy_yaw=np.array([1.0, 0.0, 0.0]),
                               camera_rgb=np.zeros((4, 6, 3), np.uint8) if i else None)
              for i in range(3)]
    t = np.array([750_000, 1_000_000, 1_250_000, 1_500_000])
    trajs = {"ground truth": TrajectoryRecord(t, np.c_[np.arange(4.0), np.zeros((4, 2))]),
             "smoothed": TrajectoryRecord(t, np.c_[np.arange(4.0), np.zeros((4, 2))],
                                          np.tile(np.diag([4.0, 1.0, 0.25]), (4, 1, 1)))}
    ents = _read_back(write_recording(tmp_path / "r.rrd", frames, trajs))
    assert ents["/radar/cartesian"][0] == 3 and ents["/camera/image"][0] == 2
    # logged at the radar stamps (seconds since the epoch) and the frame index
    stamps_ns = sorted(v for b in ents["/radar/cartesian"][1]
                       for v in b.column("radar_time").cast("int64").to_pylist())
    assert stamps_ns == [f.t_us * 1000 for f in frames]
    assert sorted(_column(ents["/radar/cartesian"][1], "frame")) == [0, 1, 2]
    assert ents["/radar/cartesian/keypoints"][0] == 3
    strips = _column(ents["/radar/cartesian/inlier_matches"][1], "LineStrips2D:strips")
    assert len(strips) == 3 and all(len(s) == 2 for s in strips)  # the outlier is not drawn
    for key in ("ground_truth", "smoothed"):
        assert ents[f"/world/{key}/position"][0] == 4
        assert ents[f"/world/{key}/path"][2]
        (path,) = _column(ents[f"/world/{key}/path"][1], "LineStrips3D:strips")
        assert len(path[0]) == 4
    assert "/world/ground_truth/covariance" not in ents
    half = _column(ents["/world/smoothed/covariance"][1], "Ellipsoids3D:half_sizes")
    assert len(half) == 4
    np.testing.assert_allclose(sorted(half[0][0]), [1.0, 2.0, 4.0], rtol=1e-6)  # 2 sigma


def test_run_sequence_writes_a_recording(tiny_dataset, tiny_checkpoint, tmp_path):
    pytest.importorskip("rerun")
    from hybrid.cli import main

    seq = next((tiny_dataset / "val").iterdir())
    out, rrd = tmp_path / "run", tmp_path / "view" / "run.rrd"
    assert main(["run-sequence", str(seq), "--checkpoint", str(tiny_checkpoint), "--out",
                 str(out), "--rerun", str(rrd), "--json"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    n_frames, n_states = metrics["frames"], metrics["frames"] + 1
    ents = _read_back(rrd)
    assert ents["/radar/cartesian"][0] == n_frames
    assert ents["/radar/cartesian/keypoints"][0] == n_frames  # the network's matches, every frame
    assert ents["/camera/image"][0] >= n_frames - 2
    for key in ("ground_truth", "open_loop", "smoothed"):
        assert ents[f"/world/{key}/position"][0] == n_states
    assert ents["/world/smoothed/covariance"][0] == n_states
    (kp,) = _column(ents["/radar/cartesian/keypoints"][1], "Points2D:positions")[:1]
    assert len(kp) > 0
    assert (out / "plots" / "trajectories.png").is_file()  # the PNG plots stay
