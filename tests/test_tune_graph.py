"""benchmarks/tune_graph.py on the tiny checkpoint: one network pass, a table per combination,
the best overrides, clear errors."""
from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _run(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "benchmarks/tune_graph.py", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, env={"OMP_NUM_THREADS": "1", "PATH": ""})


def test_tune_graph_sweeps_on_cached_outputs(long_tiny_sequence, tiny_checkpoint, tmp_path):
    out = tmp_path / "tune"
    run = _run(tiny_checkpoint, "--data", long_tiny_sequence.parent, "--out", out,
               "--grid", "graph.learned_cov_scale=1,100", "--grid", "graph.robust_kernel=none,cauchy",
               "--write-checkpoint", out / "tuned.pt", "--select", "smoothed")
    assert run.returncode == 0, run.stderr
    rows = list(csv.DictReader((out / "tuning.csv").open()))
    assert [(float(r["learned_cov_scale"]), r["robust_kernel"], r["solver"]) for r in rows] == [
        (1.0, "none", "batch"), (1.0, "cauchy", "batch"), (100.0, "none", "batch"),
        (100.0, "cauchy", "batch")]
    # the same network outputs for every combination; wider factors lower the NEES
    assert len({r["open t_err [%]"] for r in rows}) == 1
    assert float(rows[2]["NEES smoothed"]) < float(rows[0]["NEES smoothed"])
    assert len(list((out / "cache").rglob("*.npz"))) == 1
    assert "best by smoothed t_err: --set graph.learned_cov_scale=" in run.stdout
    assert (out / "tuning.md").read_text().startswith("# Graph tuning")
    # the tuned copy carries the best settings in its config, the same weights, and a note
    from hybrid.checkpoint import load_checkpoint

    best = min(rows, key=lambda r: float(r["smoothed t_err [%]"]))
    src, tuned = load_checkpoint(tiny_checkpoint), load_checkpoint(out / "tuned.pt")
    assert tuned.config.graph.learned_cov_scale == float(best["learned_cov_scale"])
    assert tuned.config.graph.robust_kernel.value == best["robust_kernel"]
    assert tuned.config.model == src.config.model and tuned.optimizer_state is None
    assert all((tuned.model_state[k] == v).all() for k, v in src.model_state.items())
    assert "best by smoothed" in tuned.metrics["graph_tuning"]


def test_tune_graph_errors(tmp_path, tiny_dataset, tiny_checkpoint):
    run = _run(tmp_path / "none.pt", "--data", tiny_dataset, "--out", tmp_path / "t")
    assert run.returncode == 2 and "none.pt: no such checkpoint" in run.stderr
    for bad, needle in (("model.fusion=soft", "expected graph.KEY=V1"),
                        ("graph.learned_cov_scale=", "expected graph.KEY=V1")):
        run = _run(tiny_checkpoint, "--data", tiny_dataset, "--out", tmp_path / "t", "--grid", bad)
        assert run.returncode == 2 and needle in run.stderr, run.stderr
    run = _run(tiny_checkpoint, "--data", tiny_dataset, "--split", "val", "--out", tmp_path / "t",
               "--grid", "graph.learned_cov_scale=0")
    assert run.returncode == 2 and run.stderr.startswith("error: ") and "learned_cov_scale" in run.stderr
