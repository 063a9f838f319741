"""No lost work: train's run-folder guard, stale temp files, run-sequence never mixes two runs."""
from __future__ import annotations

import pytest

from hybrid.cli import main
from hybrid.errors import ConfigError, OutputError
from hybrid.train.run_folder import prepare_run_folder
from hybrid.train.trainer import train
from tiny import tiny_config


def _earlier_run(folder):
    folder.mkdir()
    for name in ("last.pt", "best.pt", "history.json", "notes.txt"):
        (folder / name).write_text(name)
    (folder / ".last.pt.abc123.tmp").write_bytes(b"half a checkpoint (killed mid-write)")
    return folder


def test_non_empty_run_folder_is_refused_before_any_data_is_read(tmp_path):
    run = _earlier_run(tmp_path / "run")
    with pytest.raises(OutputError, match="not empty.*--resume.*--overwrite"):
        train(tiny_config(), tmp_path / "no-such-data", run)  # data would fail later
    assert sorted(p.name for p in run.iterdir()) == ["best.pt", "history.json", "last.pt", "notes.txt"]


def test_overwrite_deletes_only_the_runs_own_outputs_once_the_inputs_are_checked(tmp_path, tiny_dataset):
    from hybrid.checkpoint import load_checkpoint
    from hybrid.errors import DataError

    run = _earlier_run(tmp_path / "run")
    with pytest.raises(DataError, match="train/"):  # refused: the earlier run stays whole
        train(tiny_config(), tmp_path / "no-such-data", run, overwrite=True)
    assert sorted(p.name for p in run.iterdir()) == ["best.pt", "history.json", "last.pt", "notes.txt"]
    train(tiny_config(), tiny_dataset, run, overwrite=True)
    assert (run / "notes.txt").read_text() == "notes.txt"
    assert load_checkpoint(run / "last.pt").epoch == 1


def test_resume_keeps_the_run_and_removes_stale_temps(tmp_path):
    run = _earlier_run(tmp_path / "run")
    prepare_run_folder(run, resume=True, overwrite=False)
    assert sorted(p.name for p in run.iterdir()) == ["best.pt", "history.json", "last.pt", "notes.txt"]
    with pytest.raises(ConfigError):
        prepare_run_folder(run, resume=True, overwrite=True)


def test_new_or_empty_folder_is_fine(tmp_path):
    prepare_run_folder(tmp_path / "new", resume=False, overwrite=False)
    assert not (tmp_path / "new").exists()  # nothing created by the check
    (tmp_path / "empty").mkdir()
    prepare_run_folder(tmp_path / "empty", resume=False, overwrite=False)


def test_run_sequence_never_leaves_a_folder_mixing_two_runs(tiny_dataset, tiny_checkpoint, tmp_path):
    seq = next((tiny_dataset / "val").iterdir())
    out = tmp_path / "run"
    base = ["run-sequence", str(seq), "--checkpoint", str(tiny_checkpoint), "--out", str(out)]
    assert main(base + ["--gnss"]) == 0
    gnss_files = [p.relative_to(out) for p in out.glob("trajectories/**/smoothed_gnss_*")]
    assert len(gnss_files) == 13, gnss_files  # as estimated, 2d, 3d, each with its gt (txt + tum); cov
    assert (out / "trajectories" / "smoothed_gnss_cov.csv").is_file()
    (out / "mine.txt").write_text("a user's file is not ours to delete")
    (out / "trajectories" / ".smoothed_radar.txt.x1y2.tmp").write_text("killed mid-write")
    assert main(base) == 0
    assert not (out / "trajectories" / ".smoothed.txt.x1y2.tmp").exists()
    assert not list(out.glob("trajectories/**/smoothed_gnss*"))
    assert (out / "trajectories" / "smoothed_radar.txt").is_file() and (out / "mine.txt").is_file()
