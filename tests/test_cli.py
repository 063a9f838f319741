"""The CLI: every subcommand has --help; project errors are one line on stderr with exit 2."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hybrid.cli import build_parser, main

SUBCOMMANDS = ["inspect", "metrics", "simulate", "train", "run-sequence", "evaluate"]


def test_top_level_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in SUBCOMMANDS:
        assert name in out


@pytest.mark.parametrize("name", SUBCOMMANDS)
def test_subcommand_help(name, capsys):
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0
    assert "usage: hybrid " + name in capsys.readouterr().out


def test_console_script_entry_point():
    proc = subprocess.run([sys.executable, "-m", "hybrid", "--version"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and "raci-hybrid" in proc.stdout


def test_metrics_on_real_boreas_demo(boreas_demo, capsys):
    pred = boreas_demo / "pred" / "3d" / "boreas-2021-08-05-13-34.txt"
    seq = boreas_demo / "gt" / "boreas-2021-08-05-13-34"
    assert main(["metrics", str(pred), str(seq), "--json", "--dim", "3"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res) == {"protocol", "frame", "n_poses", "t_err_pct", "r_err_deg_per_m",
                        "r_err_deg_per_100m", "n_segments", "per_length"}
    assert (res["protocol"], res["frame"], res["n_segments"]) == ("3d", "applanix", 8092)
    assert abs(res["t_err_pct"] - 1.1094) < 5e-4
    assert abs(res["r_err_deg_per_m"] - 0.00442) < 2e-5
    assert [r["length_m"] for r in res["per_length"]] == [100, 200, 300, 400, 500, 600, 700, 800]
    assert main(["metrics", str(pred), str(seq), "--protocol", "3d"]) == 0
    assert "mean" in capsys.readouterr().out
    assert main(["metrics", str(pred), str(seq), "--frame", "applanix"]) == 0
    capsys.readouterr()
    # the devkit's file declares no frame: without --protocol or --frame, one line and exit 2
    assert main(["metrics", str(pred), str(seq)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "declares no frame" in err


@pytest.mark.parametrize("argv, needle", [
    (["inspect", "/nonexistent/boreas-x"], "boreas-x"),
    (["metrics", "/nonexistent/pred.txt", "/nonexistent/seq"], "nonexistent"),
    (["simulate", "--out", "{tmp}", "--weather", "hail"], "hail"),
    (["simulate", "--out", "{tmp}", "--trajectory", "moon:1:2"], "moon"),
    (["train", "--data", "{tmp}", "--out", "{tmp}/run"], "train/"),
    (["inspect", "{tmp}", "--set", "data.bogus=1"], "data.bogus"),
    (["evaluate", "--checkpoint", "{tmp}/none.pt", "--data", "{tmp}", "--out", "{tmp}/e"],
     "no Boreas sequence found"),
])
def test_user_errors_are_one_line_exit_2(argv, needle, tmp_path, capsys):
    argv = [a.format(tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err


def test_parser_rejects_bad_choice():
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["metrics", "a", "b", "--dim", "4"])
    assert exc.value.code == 2
