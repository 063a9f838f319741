"""RunOutputs: staged outputs moved into --out at the end, only hybrid's own files replaced or
removed (the manifest), a lock against a second writer."""
from __future__ import annotations

import json

import pytest

from hybrid.errors import OutputError
from hybrid.outdir import MANIFEST, RunOutputs, acquire_lock, path_below, safe_name

PATTERNS = ("metrics.json", "plots/*.png")


def _run(out, files: dict[str, str], command="run-sequence", inputs=()):
    with RunOutputs(out, PATTERNS, inputs=inputs, command=command) as o:
        for rel, text in files.items():
            (o.stage / rel).parent.mkdir(parents=True, exist_ok=True)
            (o.stage / rel).write_text(text)
        assert not (out / "metrics.json").exists() or (out / "metrics.json").read_text() != text
        return o.commit()


def test_outputs_appear_only_at_commit_and_stale_ones_go(tmp_path):
    out = tmp_path / "out"
    _run(out, {"metrics.json": "1", "plots/a.png": "a"})
    assert json.loads((out / MANIFEST).read_text()).keys() == {"metrics.json", "plots/a.png"}
    _run(out, {"metrics.json": "2", "plots/b.png": "b"})
    assert (out / "metrics.json").read_text() == "2" and not (out / "plots" / "a.png").exists()
    assert not list(out.glob(".incoming-*"))


def test_a_users_file_is_never_replaced_or_removed(tmp_path):
    out = tmp_path / "out"
    (out / "plots").mkdir(parents=True)
    (out / "plots" / "mine.png").write_text("mine")
    with pytest.raises(OutputError, match=r"mine\.png: not written by hybrid"):
        _run(out, {"metrics.json": "1"})
    (out / "plots" / "mine.png").unlink()
    _run(out, {"metrics.json": "1", "plots/a.png": "a"})
    (out / "plots" / "a.png").write_text("edited by the user")
    with pytest.raises(OutputError, match="changed since hybrid wrote it"):
        _run(out, {"metrics.json": "2"})
    assert (out / "plots" / "a.png").read_text() == "edited by the user"


def test_an_input_in_out_is_refused(tmp_path):
    out = tmp_path / "out"
    _run(out, {"metrics.json": "1"})
    with pytest.raises(OutputError, match="an input of this run"):
        _run(out, {"metrics.json": "2"}, inputs=(out / "metrics.json",))


def test_another_commands_files_are_not_stale(tmp_path):
    out = tmp_path / "out"
    _run(out, {"plots/a.png": "a"}, command="evaluate")
    _run(out, {"metrics.json": "1"}, command="run-sequence")
    assert (out / "plots" / "a.png").read_text() == "a"


def test_a_second_writer_is_refused(tmp_path):
    import os

    fd = acquire_lock(tmp_path / "out")
    try:
        with pytest.raises(OutputError, match="another hybrid run"):
            _run(tmp_path / "out", {"metrics.json": "1"})
    finally:
        os.close(fd)
    _run(tmp_path / "out", {"metrics.json": "1"})


@pytest.mark.parametrize("name, expected", [("boreas-2021-01-26", "boreas-2021-01-26"), ("/etc/x", "_etc_x"),
                                            ("../../x", "____x"), ("..", "_"), ("a/b", "a_b")])
def test_names_from_files_become_plain_folder_names(name, expected, tmp_path):
    assert safe_name(name, "sequence") == expected
    assert path_below(tmp_path, safe_name(name, "sequence")).parent == tmp_path


def test_path_below_refuses_escapes(tmp_path):
    for rel in ("/etc/passwd", "../x", "a/../../x"):
        with pytest.raises(OutputError, match="outside"):
            path_below(tmp_path, rel)
