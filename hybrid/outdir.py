"""Output folders of the commands: fail early on an unusable ``--out``, never mix two runs.

``check_output_dir`` runs before any expensive work (a file where a folder is expected, a
folder that cannot be written). ``clear_outputs`` removes a command's own known outputs of an
earlier run just before the new ones are written, so a folder never holds a ``smoothed_gnss``
trajectory of one run beside the ``metrics.json`` of another; files it does not know are left.
``remove_stale_temps`` deletes the ``.NAME.*.tmp`` files an atomic write leaves when the process
is killed between writing and renaming.
"""
from __future__ import annotations

import logging
import os
import re
import tempfile
from pathlib import Path
from typing import Iterable

from hybrid.errors import OutputError

log = logging.getLogger(__name__)


def check_output_dir(path: str | Path, what: str = "--out") -> Path:
    """``path`` as a Path after checking that it is, or can become, a writable folder.

    Nothing is created: the nearest existing ancestor must be a folder we can write into.
    Raises:
        OutputError: ``path`` (or an ancestor) is a file, or the folder is not writable.
    """
    path = Path(path)
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        where = "is a file" if probe == path else f"is below the file {probe}"
        raise OutputError(f"{what} {path} {where}; expected a folder")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".write-test.", suffix=".tmp", dir=probe)
        os.close(fd)
        os.unlink(tmp)
    except OSError as err:
        raise OutputError(f"{what} {path}: cannot write into {probe} ({err.strerror})") from err
    return path


def clear_outputs(out_dir: str | Path, relative_paths: Iterable[str]) -> list[Path]:
    """Delete the files ``out_dir/<relative path>`` that exist; returns the deleted ones."""
    out_dir = Path(out_dir)
    removed = []
    for rel in relative_paths:
        p = out_dir / rel
        if p.is_file() or p.is_symlink():
            p.unlink()
            removed.append(p)
    if removed:
        log.info("%s: removed %d output file(s) of an earlier run", out_dir, len(removed))
    return removed


def remove_stale_temps(folder: str | Path, pattern: str = ".*.tmp") -> list[Path]:
    """Delete temp files matching ``pattern`` in ``folder`` (left by a killed atomic write)."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    stale = [p for p in folder.glob(pattern) if p.is_file()]
    for p in stale:
        p.unlink()
    if stale:
        log.info("%s: removed %d stale temp file(s) of an interrupted write", folder, len(stale))
    return stale


_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]")


def safe_name(text: str, fallback: str, where: str = "") -> str:
    """``text`` as one plain folder name: a name read from a file (a bag's ``metadata.yaml``,
    a topic) must never reach a path as ``/abs``, ``..`` or ``a/b``. Characters other than
    letters, digits and ``. _ + -`` become ``_``, leading dots go; an empty result is
    ``fallback``. A changed name is logged with ``where`` (the file it came from)."""
    name = re.sub(r"\.\.+", "_", _UNSAFE.sub("_", str(text))).lstrip(".")
    if not name:
        name = _UNSAFE.sub("_", fallback).lstrip(".") or "sequence"
    if name != text:
        log.warning("%s: name %r is not a plain folder name; using %r", where or "input", text, name)
    return name


def path_below(root: str | Path, rel: str | Path, what: str = "output") -> Path:
    """``root/rel`` after checking that it resolves inside ``root`` (links followed).

    Raises:
        OutputError: ``rel`` is absolute, climbs out with ``..`` or through a link.
    """
    root = Path(root)
    target = root / rel
    base = root.resolve()
    if Path(rel).is_absolute() or base not in target.resolve().parents:
        raise OutputError(f"{what} {rel!s:.120} would be written outside {root}")
    return target
