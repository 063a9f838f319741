"""GNSS outliers in a sequence's gnss.csv: the innovation gate keeps them out of the
smoothed + GNSS trajectory (smooth() and run-sequence's metrics.json)."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from graphs.config import GraphConfig
from hybrid.cli import main
from hybrid.data.frames import build_frames
from hybrid.data.gnss import GnssFixes, read_gnss_csv, write_gnss_csv
from hybrid.data.sequence import BoreasSequence
from hybrid.engine.smoothing import GnssOptions
from hybrid.evaluation import smooth
from hybrid.engine.sources import perturbed_ground_truth
from tiny import tiny_config


def move_fixes(seq_dir: Path, rows: list[int], offset_m: float = 50.0) -> None:
    """Move the fixes ``rows`` of ``applanix/gnss.csv`` by ``offset_m`` east (outliers)."""
    path = seq_dir / "applanix" / "gnss.csv"
    fixes = read_gnss_csv(path)
    pos = fixes.pos_enu.copy()
    pos[rows, 0] += offset_m
    write_gnss_csv(path, GnssFixes(fixes.t_us, pos, fixes.sigma_enu_m))


def _ate(out) -> float:
    err = np.linalg.norm(out.smoothed.positions - out.ground_truth.positions, axis=1)
    return float(np.sqrt(np.mean(err**2)))


def test_four_50m_outliers_do_not_raise_the_smoothed_gnss_error(long_tiny_sequence, tmp_path):
    cfg = tiny_config()
    bad_dir = tmp_path / long_tiny_sequence.name
    shutil.copytree(long_tiny_sequence, bad_dir)
    n_fixes = len(read_gnss_csv(bad_dir / "applanix" / "gnss.csv"))
    move_fixes(bad_dir, [n_fixes // 5, 2 * n_fixes // 5, 3 * n_fixes // 5, 4 * n_fixes // 5])
    ate = {}
    for name, root in (("clean", long_tiny_sequence), ("outliers", bad_dir)):
        seq = BoreasSequence(root, cfg.data)
        rel = perturbed_ground_truth(build_frames(seq, cfg.data),
                                     np.array([0.2, 0.2, 0.2, 0.01, 0.01, 0.01]), seed=1)
        rel.pose[:, 5] += np.radians(1.0)  # a drifting source: GNSS matters
        for gate in (21.1, 0.0):
            out = smooth(seq, rel, cfg.data, GraphConfig(gnss_gate_chi2=gate), "batch", gnss=GnssOptions())
            ate[name, gate] = (_ate(out), out.smoothed_result.gnss_rejected)
    assert ate["clean", 21.1][1] == 0
    assert ate["outliers", 21.1][1] == 4
    assert ate["outliers", 21.1][0] <= 1.1 * ate["clean", 21.1][0] + 0.02, ate
    assert ate["outliers", 0.0][0] > 2.0 * ate["clean", 0.0][0], ate  # ungated, they do harm


def test_run_sequence_counts_the_rejected_fixes(tiny_dataset, tiny_checkpoint, tmp_path, caplog):
    seq = tmp_path / "seq"
    shutil.copytree(next((tiny_dataset / "val").iterdir()), seq)
    n_fixes = len(read_gnss_csv(seq / "applanix" / "gnss.csv"))
    # the one-epoch tiny network claims metres of uncertainty per frame: its outliers must be
    # farther off than a trained one's to be told apart from drift
    move_fixes(seq, [1, 3, 5, 7], offset_m=300.0)  # not in a row: a repeated offset is drift
    # The gate alone is under test: start from the true first pose (half of these fixes are
    # outliers, more than the GNSS start's heading vote outvotes, hybrid/engine/initial_pose.py).
    cfg = tiny_config()
    s = BoreasSequence(seq, cfg.data)
    T_enu_b0 = s.poses("radar").T_enu_sensor[0] @ np.linalg.inv(s.calib.T_applanix_radar)
    start = ",".join(f"{v:.9f}" for v in T_enu_b0[:3].ravel())
    rc = main(["run-sequence", str(seq), "--checkpoint", str(tiny_checkpoint), "--out",
               str(tmp_path / "run"), "--gnss", f"--initial-pose={start}"])
    assert rc == 0
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())["smoothed_gnss"]
    # fixes outside the radar states have no interval to attach to and are not counted
    assert m["gnss_rejected"] == 4 and 4 < m["gnss_fixes"] <= n_fixes
    assert sum("innovation gate" in r.getMessage() for r in caplog.records) == 1
