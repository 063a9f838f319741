"""Hostile or implausible inputs through the real CLI (a subprocess each): nothing a file names
is unpickled, nothing outside --out is written, implausible data is refused in one line naming
the file (exit 2) or skipped with one warning, and a user's files are never replaced."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import hostile
from tiny import write_tiny_config


def cli(*args: str | Path) -> tuple[int, str]:
    """``hybrid -q ARGS`` in a subprocess (PYTHONPATH inherited, so this tree's code runs)."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "hybrid.cli", "-q", *map(str, args)],
                          capture_output=True, text=True, timeout=600, env=env)
    return proc.returncode, proc.stderr


def one_line_error(rc: int, err: str, *words: str | Path) -> str:
    """The run failed with exit 2 and one error line (the last) holding ``words``."""
    assert rc == 2 and "Traceback" not in err, err
    errors = [ln for ln in err.splitlines() if ": error: " in ln]
    assert len(errors) == 1 and err.strip().splitlines()[-1] == errors[0], err
    for w in words:
        assert str(w) in errors[0], (w, errors[0])
    return errors[0]


@pytest.fixture(scope="module")
def seq(tiny_dataset) -> Path:
    return next((tiny_dataset / "val").iterdir())


@pytest.fixture(scope="module")
def tiny_yaml(tmp_path_factory) -> Path:
    return write_tiny_config(tmp_path_factory.mktemp("cfg") / "tiny.yaml")


def _run(seq: Path, ckpt: Path, out: Path, *extra: str | Path) -> tuple[int, str]:
    return cli("run-sequence", seq, "--checkpoint", ckpt, "--out", out, *extra)


# --- 1. nothing a user or a file names is unpickled --------------------------------------------

def test_checkpoint_payload_never_runs(seq, tmp_path):
    marker = tmp_path / "ran"
    evil = hostile.evil_torch(tmp_path / "evil.pt", marker)
    one_line_error(*_run(seq, evil, tmp_path / "out"), evil, "not a readable raci-hybrid checkpoint")
    assert not marker.exists()


def test_resume_checkpoint_payload_never_runs(tiny_dataset, tiny_yaml, tmp_path):
    marker, run = tmp_path / "ran", tmp_path / "run"
    run.mkdir()
    hostile.evil_pickle(run / "last.pt", marker)
    rc, err = cli("train", "--data", tiny_dataset, "--out", run, "--config", tiny_yaml, "--resume")
    one_line_error(rc, err, run / "last.pt")
    assert not marker.exists()
    assert sorted(p.name for p in run.iterdir()) == ["last.pt"]  # a refused resume writes nothing


def test_init_from_payload_never_runs(tiny_dataset, tiny_yaml, tmp_path):
    marker = tmp_path / "ran"
    evil = hostile.evil_torch(tmp_path / "init.pt", marker)
    rc, err = cli("train", "--data", tiny_dataset, "--out", tmp_path / "run", "--config", tiny_yaml,
                  "--set", f"train.init_from=[{evil}]")
    one_line_error(rc, err, evil)
    assert not marker.exists() and not (tmp_path / "run").exists()


def test_heads_cache_payload_never_runs(tiny_dataset, tiny_yaml, tiny_checkpoint, tmp_path):
    marker = tmp_path / "ran"
    cache = hostile.evil_torch(tmp_path / "enc.pt", marker, key="x", train={}, val=[])
    before = cache.read_bytes()
    rc, err = cli("train", "--data", tiny_dataset, "--out", tmp_path / "run", "--config", tiny_yaml,
                  "--set", "train.stage=heads", "--set", f"train.heads_cache={cache}",
                  "--set", f"train.init_from=[{tiny_checkpoint}]")
    one_line_error(rc, err, cache, "heads cache")
    assert not marker.exists() and cache.read_bytes() == before  # neither run nor overwritten
    assert not (tmp_path / "run").exists()


def test_evaluate_cache_payload_never_runs(seq, tiny_checkpoint, tmp_path):
    """A cache entry that would need unpickling is not read: it is recomputed (the cache is
    evaluate's own folder), and the payload never runs."""
    marker, cache = tmp_path / "ran", tmp_path / "cache"
    hostile.evil_npz(cache / tiny_checkpoint.stem / f"{seq.name}.npz", marker)
    rc, err = cli("evaluate", "--checkpoint", tiny_checkpoint, "--data", seq, "--out", tmp_path / "e",
                  "--cache", cache, "--no-plots", "--no-gnss")
    assert rc == 0, err
    assert not marker.exists()
    assert (tmp_path / "e" / "results.md").is_file()


# --- 3. plausibility --------------------------------------------------------------------------

@pytest.mark.parametrize("edit, words", [
    (hostile.gyro_in_deg_per_s, ["deg/s"]),
    (hostile.acc_in_g, ["looks like g, not m/s^2"]),
    (hostile.gravity_flipped, ["upside down"]),
    (hostile.gyro_saturated, ["saturated"]),
    (hostile.imu_cut_short, ["IMU ends at", "before the last radar scan"]),
], ids=["gyro-deg-per-s", "acc-in-g", "gravity-flipped", "gyro-saturated-1s", "imu-cut-short"])
def test_implausible_imu_is_refused_naming_the_file(seq, tiny_checkpoint, tmp_path, edit, words):
    bad = hostile.copy_sequence(seq, tmp_path)
    edit(bad)
    rc, err = _run(bad, tiny_checkpoint, tmp_path / "out")
    one_line_error(rc, err, bad / "applanix" / "imu_raw.csv", *words)
    assert not (tmp_path / "out").exists()


def test_one_blank_scan_is_skipped_with_one_warning(seq, tiny_checkpoint, tmp_path):
    bad = hostile.copy_sequence(seq, tmp_path)
    hostile.blank_scans(bad, slice(5, 6))
    rc, err = _run(bad, tiny_checkpoint, tmp_path / "out")
    assert rc == 0, err
    blank = [ln for ln in err.splitlines() if "blank radar scan" in ln]
    assert len(blank) == 1 and hostile.radar_scans(bad)[5].name in blank[0], err


def test_every_scan_blank_is_an_error(seq, tiny_checkpoint, tmp_path):
    bad = hostile.copy_sequence(seq, tmp_path)
    hostile.blank_scans(bad, slice(None))
    n = len(hostile.radar_scans(bad))
    one_line_error(*_run(bad, tiny_checkpoint, tmp_path / "out"), bad, f"{n} of {n} radar scans unusable")
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_duplicated_scan_names_both_files(seq, tiny_checkpoint, tmp_path):
    bad = hostile.copy_sequence(seq, tmp_path)
    src, dup = hostile.duplicated_scan(bad)
    one_line_error(*_run(bad, tiny_checkpoint, tmp_path / "out"), dup, src.name, "1 µs after")


def test_gnss_without_fixes_is_an_error(seq, tiny_checkpoint, tmp_path):
    bad = hostile.copy_sequence(seq, tmp_path)
    hostile.empty_gnss(bad)
    one_line_error(*_run(bad, tiny_checkpoint, tmp_path / "out", "--gnss"),
                   bad / "applanix" / "gnss.csv", "0 fix(es)")


def test_changed_checkpoint_bytes_are_refused(seq, tiny_checkpoint, tmp_path):
    bad = hostile.checkpoint_bytes_flipped(tiny_checkpoint, tmp_path / "flipped.pt")
    one_line_error(*_run(seq, bad, tmp_path / "out"), bad, "model_sha256")


def test_nan_weights_name_the_checkpoint(seq, tiny_checkpoint, tmp_path):
    bad = hostile.checkpoint_nan(tiny_checkpoint, tmp_path / "nan.pt")
    one_line_error(*_run(seq, bad, tmp_path / "out"), bad, "NaN/Inf")


def test_unknown_config_section_is_refused_with_a_checkpoint(seq, tiny_checkpoint, tmp_path):
    typo = hostile.config_with_typo(tmp_path / "typo.yaml")
    one_line_error(*_run(seq, tiny_checkpoint, tmp_path / "out", "--config", typo), typo, "grpah")


# --- 4. user files are never lost ---------------------------------------------------------------

def test_config_passed_in_out_is_never_replaced(seq, tiny_checkpoint, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    mine = out / "config.yaml"
    mine.write_text("graph:\n  robust_k: 1.5\n")
    one_line_error(*_run(seq, tiny_checkpoint, out, "--config", mine), mine, "input of this run")
    assert mine.read_text() == "graph:\n  robust_k: 1.5\n"


def test_rerun_replaces_only_its_own_files(seq, tiny_checkpoint, tmp_path):
    out = tmp_path / "out"
    assert _run(seq, tiny_checkpoint, out)[0] == 0
    (out / "notes.txt").write_text("mine")
    rc, err = _run(seq, tiny_checkpoint, out)
    assert rc == 0, err
    assert (out / "notes.txt").read_text() == "mine" and (out / "metrics.json").is_file()
    assert not list(out.glob(".incoming-*"))
    (out / "metrics.json").unlink()
    (out / "metrics.json").write_text("{}")  # now a file hybrid did not write stands in the way
    one_line_error(*_run(seq, tiny_checkpoint, out), out / "metrics.json", "not written by hybrid")


def test_second_writer_is_refused(seq, tiny_checkpoint, tmp_path):
    from hybrid.outdir import acquire_lock

    out = tmp_path / "out"
    fd = acquire_lock(out)  # as a run in progress holds it
    try:
        one_line_error(*_run(seq, tiny_checkpoint, out), out, "another hybrid run")
    finally:
        os.close(fd)
    assert _run(seq, tiny_checkpoint, out)[0] == 0


def test_refused_resume_rewrites_nothing(tiny_dataset, tiny_yaml, tiny_checkpoint, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "last.pt").write_bytes(tiny_checkpoint.read_bytes())
    (run / "config.yaml").write_text("the run's config\n")
    rc, err = cli("train", "--data", tiny_dataset, "--out", run, "--config", tiny_yaml, "--resume",
                  "--set", "model.temporal_hidden_dim=24")
    one_line_error(rc, err, run / "last.pt", "another model config")
    assert (run / "config.yaml").read_text() == "the run's config\n"
