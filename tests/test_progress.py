"""Progress: a bar on a terminal only; a log gets a line now and then, not one per step."""
from __future__ import annotations

import logging

from hybrid import progress
from hybrid.progress import Progress


def test_no_bar_and_few_log_lines_off_a_terminal(caplog, capsys, monkeypatch):
    clock = iter(range(0, 10_000, 1))  # one second per step
    monkeypatch.setattr(progress.time, "monotonic", lambda: float(next(clock)))
    with caplog.at_level(logging.INFO, logger="hybrid.progress"):
        with Progress(300, "engine drive", enabled=True) as p:  # pytest's stderr is no terminal
            for _ in range(300):
                p.advance()
    assert "engine drive" not in capsys.readouterr().err  # no bar drawn
    lines = [r for r in caplog.records if r.name == "hybrid.progress"]
    assert 5 <= len(lines) <= 300 / progress.LOG_EVERY_S + 1  # every LOG_EVERY_S, not per frame
    assert "engine drive:" in lines[-1].getMessage()


def test_disabled_progress_says_nothing(caplog, capsys):
    with caplog.at_level(logging.INFO, logger="hybrid.progress"):
        with Progress(10, "x", enabled=False) as p:
            for _ in range(10):
                p.advance()
    assert not caplog.records and not capsys.readouterr().err
