"""The run folder of ``hybrid train``: what it holds (``last.pt``, ``best.pt``, ``history.json``,
the effective ``config.yaml``), the checks before any data is read, and the lock while a run
writes there."""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybrid.config import Config
from hybrid.configio import to_yaml
from hybrid.data.fileio import write_text_atomic
from hybrid.errors import ConfigError, OutputError
from hybrid.outdir import acquire_lock, check_output_dir, clear_outputs, remove_stale_temps

LAST = "last.pt"
BEST = "best.pt"
HISTORY = "history.json"


@dataclass
class TrainResult:
    """Where the run wrote its checkpoints, and the per-epoch history."""

    out_dir: Path
    last: Path
    best: Path | None
    history: list[dict[str, Any]] = field(default_factory=list)
    loss_weights: np.ndarray | None = None


def write_json_atomic(path: Path, obj: Any) -> None:
    write_text_atomic(path, json.dumps(obj, indent=2))


def prepare_run_folder(out_dir: Path, resume: bool, overwrite: bool, is_main: bool = True) -> None:
    """Check the run folder before any data is read.

    A non-empty folder is an earlier run: continued with ``resume``, restarted with
    ``overwrite`` (its ``last.pt``, ``best.pt`` and ``history.json`` deleted once config,
    checkpoints and data have been checked: :meth:`RunFolder.start_writing`), else refused, so
    a typo in ``--out`` cannot overwrite a week of training. Stale temp files of a killed
    checkpoint write (``.last.pt.*.tmp``) are removed (main process only).

    Raises:
        ConfigError: ``resume`` and ``overwrite`` together.
        OutputError: the folder is a file or not writable, or holds files and neither flag is set.
    """
    if resume and overwrite:
        raise ConfigError("train: --resume continues a run and --overwrite restarts it; give one")
    check_output_dir(out_dir)
    if is_main:
        remove_stale_temps(out_dir, ".*.tmp")
    if resume or not out_dir.is_dir():
        return
    found = sorted(p.name for p in out_dir.iterdir())
    if found and not overwrite:
        shown = ", ".join(found[:4]) + (", ..." if len(found) > 4 else "")
        raise OutputError(f"train: run folder {out_dir} is not empty ({shown}); pass --resume to "
                          "continue that run or --overwrite to start it again")


class RunFolder:
    """The run folder, untouched until :meth:`start_writing`: every check (config, data,
    ``--resume`` / ``init_from`` checkpoints, the heads cache) comes first, so a refused run
    rewrites nothing. Then it is locked against a second writer, an ``--overwrite``'s earlier
    checkpoints go, and the effective config is written."""

    def __init__(self, out_dir: Path, cfg: Config, overwrite: bool, is_main: bool) -> None:
        self.out_dir, self.cfg, self.overwrite, self.is_main = out_dir, cfg, overwrite, is_main
        self._lock: int | None = None

    @property
    def last(self) -> Path:
        return self.out_dir / LAST

    @property
    def best(self) -> Path:
        return self.out_dir / BEST

    def start_writing(self) -> None:
        if not self.is_main or self._lock is not None:
            return
        self._lock = acquire_lock(self.out_dir)
        if self.overwrite:
            clear_outputs(self.out_dir, (LAST, BEST, HISTORY))
        write_text_atomic(self.out_dir / "config.yaml", to_yaml(self.cfg))  # the effective config

    def write_history(self, history: list[dict[str, Any]]) -> None:
        write_json_atomic(self.out_dir / HISTORY, history)

    def result(self, history: list[dict[str, Any]], loss_weights: np.ndarray) -> TrainResult:
        return TrainResult(out_dir=self.out_dir, last=self.last, best=self.best if self.best.exists() else None,
                           history=history, loss_weights=loss_weights)

    def release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None
