"""``hybrid run-sequence`` on the real-radar pieces of ../shared/real-radar (skipped where absent):
radar-only runs (no IMU, camera or calibration), their files, and Oxford's errors against the
dataset's own ground truth (evaluation only, nothing is fitted on it)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from hybrid.cli import main
from hybrid.trajectory import read_kitti, read_tum
from real_radar import real

ROOT = Path(__file__).resolve().parents[2]
TRAJ_FILES = [f"trajectories/{n}_radar.{ext}" for n in ("open_loop", "smoothed") for ext in ("tum", "txt")]


def cli(*argv: str, timeout: float = 240) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "hybrid", *argv], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=ROOT)


def check_written(out: Path, n_scans: int) -> dict:
    for rel in (*TRAJ_FILES, "metrics.json", "plots/trajectories.png", "trajectories/smoothed_cov.csv"):
        assert (out / rel).is_file(), rel
    assert (out / "trajectories/smoothed_radar.tum").read_text().startswith("# frame: radar")
    assert len(read_tum(out / "trajectories/open_loop_radar.tum")) == n_scans
    assert len(read_kitti(out / "trajectories/smoothed_radar.txt")) == n_scans
    return json.loads((out / "metrics.json").read_text())


def test_oxford_radar_only_through_the_cli(tmp_path):
    """Per-pair errors bound well below what a flipped yaw sign (true yaws 0.1-0.7 deg per pair)
    or swapped translation axes (~2 m forward) give; the missing sensors named once."""
    out = tmp_path / "out"
    proc = cli("run-sequence", str(real("oxford-robotcar-tiny")), "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stderr.count("no IMU, camera or calibration in") == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    m = check_written(out, 11)
    assert (out / "trajectories/ground_truth_radar.tum").is_file()
    assert m["ground_truth"] and m["layout"] == "oxford" and m["frames"] == 10
    assert m["missing_sensors"] == ["IMU", "camera", "calibration"]
    for name in ("open_loop", "smoothed"):
        r = m[name]
        assert r["pair_translation_error_m"]["mean"] < 0.15, r
        assert r["pair_translation_error_m"]["max"] < 0.3, r
        assert r["pair_yaw_error_deg"]["mean"] < 0.25, r
        assert r["pair_yaw_error_deg"]["max"] < 0.5, r
        assert r["ate_rmse_m"] < 0.3, r
    forward = np.array([p["x_m"] for p in m["pairs"]])
    assert np.all((forward > 1.4) & (forward < 2.6))  # ~1.9 m ahead per scan, x forward


def test_radiate_fog_runs_end_to_end(tmp_path, caplog):
    out = tmp_path / "fog"
    assert main(["run-sequence", str(real("radiate-tiny-foggy")), "--out", str(out)]) == 0
    m = check_written(out, 18)
    assert not m["ground_truth"] and "no ground truth" in m["open_loop"]["error"]
    assert m["frames"] == 17 and not m["gaps"]
    steps = np.array([p["x_m"] for p in m["pairs"]])
    assert np.all(steps > 1.0)  # the car drives on through the fog, ~10 m/s


def test_mulran_frames_with_a_gap_run_end_to_end(tmp_path, caplog):
    """Scans 0, 1 and 10: the pair (1, 10) is measured with its true dt and named in one line."""
    out = tmp_path / "mulran"
    assert main(["run-sequence", str(real("mulran-frames")), "--out", str(out)]) == 0
    m = check_written(out, 3)
    assert not m["ground_truth"]
    assert [g["pair"] for g in m["gaps"]] == [1] and 7 < m["gaps"][0]["scan_periods"] < 10
    assert sum("scan periods apart" in r.getMessage() for r in caplog.records) == 1


def test_a_folder_of_no_layout_is_one_line_exit_2(tmp_path):
    (tmp_path / "notes.txt").write_text("not radar\n")
    proc = cli("run-sequence", str(tmp_path), "--out", str(tmp_path / "out"), timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "matches no radar layout" in lines[0]
    assert not (tmp_path / "out").exists()


def test_sensor_options_on_a_radar_folder_and_a_single_scan(tmp_path, capsys):
    assert main(["run-sequence", str(real("mulran-frames")), "--gnss", "--out", str(tmp_path / "o")]) == 2
    assert "takes no --gnss" in capsys.readouterr().err
    assert main(["run-sequence", str(real("boreas-rt-frame")), "--out", str(tmp_path / "b")]) == 2
    assert "needs at least 2" in capsys.readouterr().err
    assert not (tmp_path / "o").exists() and not (tmp_path / "b").exists()
