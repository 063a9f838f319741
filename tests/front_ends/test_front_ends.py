"""Front ends as plug-ins: every front end runs through the same engine, graph and outputs."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from hybrid.cli import main
from hybrid.engine.front_end import FrontEnd

CLASSICAL = ["radar-icp", "correlation",
             pytest.param("kiss-icp", marks=pytest.mark.skipif(
                 importlib.util.find_spec("kiss_icp") is None, reason="kiss extra not installed"))]


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}


def _keys(value, where=""):
    """Every key path of a metrics.json (list entries by their first element)."""
    if isinstance(value, dict):
        return {k for key, v in value.items() for k in {f"{where}/{key}"} | _keys(v, f"{where}/{key}")}
    if isinstance(value, list) and value and isinstance(value[0], dict):
        return _keys(value[0], f"{where}[]")
    return set()


@pytest.fixture(scope="module")
def network_run(tiny_dataset, tiny_checkpoint, tmp_path_factory):
    seq = next((tiny_dataset / "val").iterdir())
    out = tmp_path_factory.mktemp("network")
    assert main(["run-sequence", str(seq), "--checkpoint", str(tiny_checkpoint), "--out", str(out),
                 "--gnss", "--json"]) == 0
    return seq, out


@pytest.mark.parametrize("name", CLASSICAL)
def test_run_sequence_front_end_writes_what_the_network_run_writes(name, network_run, tmp_path, capsys):
    seq, net_out = network_run
    out = tmp_path / name
    assert main(["run-sequence", str(seq), "--front-end", name, "--out", str(out), "--gnss",
                 "--json"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    reference = json.loads((net_out / "metrics.json").read_text())
    assert _files(out) == _files(net_out)
    assert _keys(metrics) == _keys(reference)
    assert metrics["front_end"] == name and metrics["checkpoint"] is None
    for run in ("open_loop", "smoothed", "smoothed_gnss"):
        assert np.isfinite(metrics[run]["ate_m"])
    assert metrics["smoothed_gnss"]["ate_m"] < 5.0  # GNSS holds any front end near the truth


def test_checkpoint_is_an_alias_of_front_end(network_run, tiny_checkpoint, tmp_path):
    seq, net_out = network_run
    out = tmp_path / "alias"
    assert main(["run-sequence", str(seq), "--front-end", str(tiny_checkpoint), "--out", str(out),
                 "--gnss", "--json"]) == 0
    a = json.loads((out / "metrics.json").read_text())
    b = json.loads((net_out / "metrics.json").read_text())
    assert a["smoothed"]["ate_m"] == b["smoothed"]["ate_m"] and a["front_end"] == b["front_end"]


def test_unknown_front_end_is_one_line_exit_2(network_run, tmp_path, capsys):
    seq, _ = network_run
    assert main(["run-sequence", str(seq), "--front-end", "no-such", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "radar-icp, kiss-icp, correlation" in err


def test_every_registered_front_end_implements_the_interface(network_run):
    from hybrid.front_ends import REGISTRY, resolve_front_end
    from hybrid.data.sequence import BoreasSequence

    seq_dir, _ = network_run
    for name in REGISTRY:
        if name == "kiss-icp" and importlib.util.find_spec("kiss_icp") is None:
            continue
        choice = resolve_front_end(name)
        fe = choice.make(BoreasSequence(seq_dir, choice.cfg.data).calib)
        assert isinstance(fe, FrontEnd) and fe.name == name and fe.measures == choice.measures
    from hybrid.front_ends.correlation import MEASURES

    assert MEASURES == {"rotation_measured": False, "planar": True}  # the gyro's rotation


def test_evaluate_radar_icp_through_the_engine_equals_the_scan_pairs(network_run):
    """baseline:radar-icp's relative poses through the engine are register_scans over the
    reader's frames, each warm-started from the previous frame's result."""
    from hybrid.baselines.radar_icp import register_scans
    from hybrid.data.frames import build_frames
    from hybrid.data.sequence import BoreasSequence
    from hybrid.geometry import pose_to_vec
    from hybrid.pipeline.evaluated_model import EvaluatedModel

    seq_dir, _ = network_run
    model = EvaluatedModel("baseline:radar-icp", (), None, "cpu")
    seq = BoreasSequence(seq_dir, model.cfg.data)
    rel = model.relative_poses(seq)
    frames = build_frames(seq, model.cfg.data)
    assert [(f.t0_us, f.t1_us) for f in rel.frames] == [(f.t0_us, f.t1_us) for f in frames]
    prev, expected = None, []
    for f in frames:
        prev = register_scans(seq.load_radar(f.index), seq.load_radar(f.index + 1), T_init=prev)
        expected.append(pose_to_vec(prev))
    np.testing.assert_allclose(rel.pose, np.stack(expected), atol=1e-12)
    assert model.measured() == {"rotation_measured": True, "planar": True}
