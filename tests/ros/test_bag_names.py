"""Names a bag carries (its metadata.yaml ``name``, file messages) never become paths outside
the output folder: an absolute or ``..`` name is made a plain folder name."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

pytest.importorskip("rosbags")

from hybrid.ros.bag import BagSource, export_bag, import_bag  # noqa: E402


@pytest.fixture(scope="module")
def sequence(tmp_path_factory) -> Path:
    from hybrid.sim.writer import simulate_sequence
    from tiny import tiny_sim_config

    return simulate_sequence(tmp_path_factory.mktemp("nameseq"), "procedural:12", "rain", 4,
                             tiny_sim_config())


def _bag_named(sequence: Path, tmp: Path, name: str) -> Path:
    """An exported bag whose carried metadata.yaml says ``name: <name>``."""
    copy = tmp / "src" / sequence.name
    shutil.copytree(sequence, copy)
    meta = copy / "metadata.yaml"
    lines = [ln for ln in meta.read_text().splitlines() if not ln.startswith("name:")]
    meta.write_text("\n".join([f"name: '{name}'"] + lines) + "\n")
    return export_bag(copy, tmp / "hostile.bag")


@pytest.mark.parametrize("kind", ["absolute", "dotdot"])
def test_bag_name_cannot_reach_outside_the_output(sequence, tmp_path, kind):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "precious.txt").write_text("a user's file\n")
    out = tmp_path / "run" / "sequence"
    name = str(victim) if kind == "absolute" else "../../victim"
    bag = _bag_named(sequence, tmp_path, name)
    for _ in range(2):  # a rerun replaces the imported folder: it must be the one under out
        seq = import_bag(bag, out, overwrite=True)
        assert seq.parent == out and out.resolve() in seq.resolve().parents
    assert (victim / "precious.txt").read_text() == "a user's file\n"
    assert sorted(p.name for p in victim.iterdir()) == ["precious.txt"]
    assert ".." not in seq.name and "/" not in seq.name
    assert BagSource(bag).name == seq.name


def test_corrupt_radar_message_is_skipped_naming_bag_and_stamp(sequence, tmp_path, tiny_checkpoint):
    import json
    import os
    import subprocess
    import sys

    import hostile

    bag = export_bag(sequence, tmp_path / "good.bag")
    bad = tmp_path / "bad.bag"
    stamp = hostile.bag_with_corrupt_radar(bag, bad)
    proc = subprocess.run([sys.executable, "-m", "hybrid.cli", "-q", "run-sequence", str(bad),
                           "--checkpoint", str(tiny_checkpoint), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=600, env=dict(os.environ, OMP_NUM_THREADS="1"))
    assert proc.returncode == 0, proc.stderr
    skipped = [ln for ln in proc.stderr.splitlines() if "unusable, skipped" in ln]
    assert len(skipped) == 1 and str(bad) in skipped[0] and f"{stamp} µs" in skipped[0], proc.stderr
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    n_scans = len(list((sequence / "radar").glob("*.png")))
    # the lost scan leaves a radar gap (> data.max_gap_radar_s) that the IMU bridges: its two
    # frames are gone
    assert metrics["frames"] == n_scans - 3
    assert not (tmp_path / "out" / "sequence").exists()  # the bag is read in place
