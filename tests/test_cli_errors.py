"""Every user mistake on every command: exit code 2 and one line on stderr, no traceback.

One row per case; each runs ``hybrid.cli.main`` in-process. ``{tmp}``, ``{file}``, ``{ckpt}``,
``{seq}`` ... in the arguments are filled in from the fixtures below.
"""
from __future__ import annotations

import logging
import os
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from hybrid.cli import main
from hybrid.checkpoint import FORMAT


def run_cli(argv: list[str], capsys) -> tuple[int, str]:
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse usage errors
        rc = exc.code
    return rc, capsys.readouterr().err


class _Evil:
    """Unpickling this would run a shell command; the checkpoint loader must refuse it."""

    def __reduce__(self):
        return (os.system, ("touch /tmp/raci-hybrid-pwned",))


@pytest.fixture(scope="module")
def files(tmp_path_factory, tiny_dataset, tiny_checkpoint) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("cli_errors")
    f = {"tmp": root, "ckpt": tiny_checkpoint}
    f["file"] = root / "a-file.txt"
    f["file"].write_text("not a folder\n")
    f["seq"] = next((tiny_dataset / "val").iterdir())
    f["bad_yaml"] = root / "bad.yaml"
    f["bad_yaml"].write_text("data:\n  window: [1, 2\n  camera_height: 3\n")
    f["dup_yaml"] = root / "dup.yaml"
    f["dup_yaml"].write_text("train:\n  epochs: 3\n  epochs: 5\n")
    f["random_pt"] = root / "random.pt"
    f["random_pt"].write_bytes(np.random.default_rng(0).bytes(4096))
    f["evil_pt"] = root / "evil.pt"
    f["evil_pt"].write_bytes(pickle.dumps({"format": FORMAT, "config": _Evil()}))
    f["noconfig_pt"] = root / "noconfig.pt"
    torch.save({"format": FORMAT, "model": {}}, f["noconfig_pt"])
    f["noepoch_pt"] = root / "noepoch.pt"
    payload = torch.load(tiny_checkpoint, weights_only=True)
    del payload["epoch"]
    torch.save(payload, f["noepoch_pt"])
    f["run"] = root / "earlier-run"
    f["run"].mkdir()
    (f["run"] / "last.pt").write_bytes(b"an earlier run's checkpoint")
    # sequences with one bad file each (copies of a valid one)
    for name, edit in _SEQ_EDITS.items():
        dst = root / f"seq-{name}" / f["seq"].name
        shutil.copytree(f["seq"], dst)
        edit(dst)
        f[f"seq_{name}"] = dst
    return f


def _imu_1e300(seq: Path) -> None:
    for name in ("imu.csv", "imu_raw.csv"):  # whichever data.imu_file reads
        path = seq / "applanix" / name
        lines = path.read_text().splitlines()
        parts = lines[5].split(",")
        parts[-1] = "1e300"
        lines[5] = ",".join(parts)
        path.write_text("\n".join(lines) + "\n")


def _gnss_text(seq: Path) -> None:
    path = seq / "applanix" / "gnss.csv"
    lines = path.read_text().splitlines()
    lines[3] = lines[3].replace(",", ",abc,", 1)
    path.write_text("\n".join(lines) + "\n")


def _metadata(seq: Path) -> None:
    (seq / "metadata.yaml").write_text("radar: {range_res_m: -1.0}\n")


def _metadata_bins(seq: Path) -> None:
    path = seq / "metadata.yaml"
    path.write_text(path.read_text().replace("range_bins: 128", "range_bins: 100"))


_SEQ_EDITS = {"imu": _imu_1e300, "gnss": _gnss_text, "metadata": _metadata, "bins": _metadata_bins}

CASES = [
    # (id, argv, words the one line must contain)
    ("train-out-is-a-file", ["train", "--data", "{tmp}", "--out", "{file}"], ["is a file"]),
    ("train-out-below-a-file", ["train", "--data", "{tmp}", "--out", "{file}/run"], ["below the file"]),
    ("train-non-empty-run", ["train", "--data", "{tmp}", "--out", "{run}"], ["not empty", "--resume", "--overwrite"]),
    ("train-resume-and-overwrite", ["train", "--data", "{tmp}", "--out", "{run}", "--resume", "--overwrite"],
     ["--resume", "--overwrite"]),
    ("run-sequence-out-is-a-file", ["run-sequence", "{seq}", "--checkpoint", "{ckpt}", "--out", "{file}"],
     ["is a file"]),
    ("simulate-out-is-a-file", ["simulate", "--out", "{file}", "--trajectory", "procedural:50"], ["{file}"]),
    ("simulate-seed-negative", ["simulate", "--out", "{tmp}/s", "--seed", "-1"], ["--seed", ">= 0"]),
    ("simulate-seed-text", ["simulate", "--out", "{tmp}/s", "--seed", "abc"], ["--seed"]),
    ("simulate-procedural-inf", ["simulate", "--out", "{tmp}/s", "--trajectory", "procedural:inf"],
     ["length_m", "inf"]),
    ("simulate-strength-nan", ["simulate", "--out", "{tmp}/s", "--strength", "nan"], ["--strength"]),
    ("simulate-workers-zero", ["simulate", "--out", "{tmp}/s", "--workers", "0"], ["--workers"]),
    ("simulate-imu-gap-past-the-end", ["simulate", "--out", "{tmp}/s", "--trajectory", "procedural:50",
                                       "--fault", "imu_gap:1000:1005"], ["imu_gap", "after the end"]),
    ("simulate-unknown-fault", ["simulate", "--out", "{tmp}/s", "--fault", "lightning:3"], ["unknown fault"]),
    ("device-bogus", ["run-sequence", "{seq}", "--checkpoint", "{ckpt}", "--out", "{tmp}/r", "--device", "bogus"],
     ["--device", "bogus"]),
    ("device-cuda-on-cpu-build", ["run-sequence", "{seq}", "--checkpoint", "{ckpt}", "--out", "{tmp}/r",
                                  "--device", "cuda"], ["--device", "cuda"]),
    ("checkpoint-without-config", ["run-sequence", "{seq}", "--checkpoint", "{noconfig_pt}", "--out", "{tmp}/r"],
     ["'config'"]),
    ("checkpoint-without-epoch", ["run-sequence", "{seq}", "--checkpoint", "{noepoch_pt}", "--out", "{tmp}/r"],
     ["'epoch'"]),
    ("checkpoint-random-bytes", ["run-sequence", "{seq}", "--checkpoint", "{random_pt}", "--out", "{tmp}/r"],
     ["not a readable raci-hybrid checkpoint"]),
    ("checkpoint-malicious-pickle", ["run-sequence", "{seq}", "--checkpoint", "{evil_pt}", "--out", "{tmp}/r"],
     ["not a readable raci-hybrid checkpoint"]),
    ("checkpoint-missing", ["evaluate", "--checkpoint", "{tmp}/none.pt", "--data", "{seq}", "--out", "{tmp}/e"],
     ["none.pt"]),
    ("config-malformed-yaml", ["inspect", "{seq}", "--config", "{bad_yaml}"], ["bad.yaml", "line"]),
    ("config-duplicate-key", ["inspect", "{seq}", "--config", "{dup_yaml}"], ["duplicate key 'epochs'", "line 2"]),
    ("set-malformed-value", ["inspect", "{seq}", "--set", "data.window=[1,"], ["--set", "not valid YAML"]),
    ("set-unknown-key", ["inspect", "{seq}", "--set", "data.windw=3"], ["windw"]),
    ("set-no-equals", ["inspect", "{seq}", "--set", "data.window"], ["KEY=VALUE"]),
    ("sequence-missing", ["run-sequence", "{tmp}/no-such-seq", "--checkpoint", "{ckpt}", "--out", "{tmp}/r"],
     ["no-such-seq"]),
    ("imu-value-1e300", ["run-sequence", "{seq_imu}", "--checkpoint", "{ckpt}", "--out", "{tmp}/r"],
     [".csv:6", "accelx = 1e+300", "plausible range"]),
    ("gnss-csv-malformed", ["run-sequence", "{seq_gnss}", "--checkpoint", "{ckpt}", "--out", "{tmp}/r", "--gnss"],
     ["gnss.csv:4"]),
    ("metadata-bad", ["run-sequence", "{seq_metadata}", "--checkpoint", "{ckpt}", "--out", "{tmp}/r"],
     ["metadata.yaml", "range_res_m"]),
    ("metadata-wrong-range-bins", ["run-sequence", "{seq_bins}", "--checkpoint", "{ckpt}", "--out", "{tmp}/r"],
     ["100"]),
    ("metrics-missing-prediction", ["metrics", "{tmp}/pred.txt", "{seq}"], ["pred.txt"]),
]


@pytest.mark.parametrize("argv, words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_user_mistake_is_one_line_and_exit_2(argv, words, files, capsys):
    if "cuda" in argv and torch.cuda.is_available():
        pytest.skip("a CUDA build with a GPU: --device cuda is valid here")
    fill = {k: str(v) for k, v in files.items()}
    argv = [a.format(**fill) for a in argv]
    rc, err = run_cli(argv, capsys)
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for w in words:
        assert w.format(**fill) in lines[0], (w, lines[0])
    assert not Path("/tmp/raci-hybrid-pwned").exists()


def test_run_sequence_with_missing_inputs_creates_no_out_folder(files, capsys):
    out = files["tmp"] / "never-created"
    rc, _ = run_cli(["run-sequence", str(files["tmp"] / "nope"), "--checkpoint", str(files["ckpt"]),
                     "--out", str(out)], capsys)
    assert rc == 2 and not out.exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_out_folder(files, capsys):
    ro = files["tmp"] / "read-only"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        rc, err = run_cli(["train", "--data", str(files["tmp"]), "--out", str(ro / "run")], capsys)
    finally:
        ro.chmod(0o755)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "cannot write" in err


def test_each_warning_cause_is_shown_once(tiny_dataset, tiny_checkpoint, tmp_path, caplog):
    """The test drive has a camera blackout, a dropped radar scan and GNSS: the smoothed and the
    smoothed + GNSS trajectories meet the same causes, each reported once."""
    seq = next((tiny_dataset / "test").iterdir())
    with caplog.at_level("INFO"):
        rc = main(["run-sequence", str(seq), "--checkpoint", str(tiny_checkpoint), "--out",
                   str(tmp_path / "r"), "--gnss"])
    assert rc == 0
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert warnings and len(warnings) == len(set(warnings)), warnings


def test_once_per_cause_filter_counts_repeats():
    from hybrid.cli import _OncePerCause

    once = _OncePerCause()

    def rec(msg: str, name: str = "hybrid", level: int = logging.WARNING) -> logging.LogRecord:
        return logging.LogRecord(name, level, __file__, 1, msg, None, None)

    assert once.filter(rec("radar gap at 5 s"))
    assert not once.filter(rec("radar gap at 5 s"))
    # the same text as a Python warning is the same cause
    assert not once.filter(rec("x.py:3: GapWarning: radar gap at 5 s\n  code", name="py.warnings"))
    assert once.filter(rec("IMU gap at 9 s"))
    assert once.filter(rec("an error", level=logging.ERROR)) and once.filter(rec("info", level=logging.INFO))
    assert once.summary() == "2 repeated warning(s) of 1 cause(s) not shown again"
