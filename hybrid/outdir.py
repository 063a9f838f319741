"""Output folders of the commands: fail early on an unusable ``--out``, never mix two runs,
never touch a file hybrid did not write.

``check_output_dir`` runs before any expensive work (a file where a folder is expected, a
folder that cannot be written). :class:`RunOutputs` holds ``--out``'s lock while a run works,
stages its outputs inside ``--out`` and moves them in at the end, replacing or removing only
the files its manifest lists (see the section below). ``clear_outputs`` removes named outputs
(``train --overwrite``: the earlier run's checkpoints). ``remove_stale_temps`` deletes the
``.NAME.*.tmp`` files an atomic write leaves when the process is killed between writing and
renaming. ``write_output_text`` writes one text output atomically. ``safe_name`` and ``path_below`` keep names read from files from becoming paths
outside a folder.
"""
from __future__ import annotations

import fnmatch
import logging
import os
import re
import tempfile
from pathlib import Path
from typing import Iterable

from hybrid.data.fileio import write_text_atomic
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


def write_output_text(path: Path, text: str) -> Path:
    """Write one output file (UTF-8) atomically, creating its folder; returns ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, text)
    return path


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


# --- one run's outputs: a lock, a staging folder, a manifest ------------------------------------
# Outputs are written into OUT/.incoming-*/ and moved into OUT only when the run has produced
# all of them, so an interrupted run leaves the earlier run's set whole. OUT/.hybrid-outputs.json
# lists the files hybrid wrote there: only those are ever replaced or removed; any other file in
# the way (a user's config.yaml) stops the run before it computes anything. The staging folder
# lives inside OUT (not beside it) so that nothing outside OUT is ever written, and so that the
# moves are renames on one file system.

MANIFEST = ".hybrid-outputs.json"
LOCK = ".hybrid.lock"
STAGE_PREFIX = ".incoming-"


def _manifest(out_dir: Path) -> dict[str, list]:
    """``{relative path: [size, mtime_ns, command]}`` of the files hybrid wrote into ``out_dir``."""
    import json

    path = out_dir / MANIFEST
    if not path.is_file():
        return {}
    try:
        listed = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise OutputError(f"{path}: unreadable record of hybrid's outputs ({err}); delete it only "
                          "if every file it covered may go") from err
    if not isinstance(listed, dict):
        raise OutputError(f"{path}: expected a mapping of hybrid's output files, found "
                          f"{type(listed).__name__}")
    return {str(k): v for k, v in listed.items()}


def _stat(path: Path) -> list[int]:
    st = path.stat()
    return [int(st.st_size), int(st.st_mtime_ns)]


def _write_manifest(out_dir: Path, files: dict[str, list]) -> None:
    import json

    write_text_atomic(out_dir / MANIFEST, json.dumps(dict(sorted(files.items())), indent=1))


def acquire_lock(out_dir: Path) -> int:
    """Create ``out_dir`` and hold its lock file (``os.close`` of the returned fd releases it;
    the kernel releases it when the process dies, so a killed run leaves no stale lock).

    Raises:
        OutputError: another process holds it.
    """
    import fcntl

    out_dir.mkdir(parents=True, exist_ok=True)
    fd = os.open(out_dir / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise OutputError(f"{out_dir}: another hybrid run is writing into this folder; wait for "
                          "it or choose another --out") from None
    return fd


class RunOutputs:
    """The outputs of one run into ``out_dir`` (a context manager holding the lock).

    ``patterns``: the command's outputs, as paths relative to ``out_dir`` or ``fnmatch``
    patterns (``trajectories/*.txt``; ``*`` also crosses ``/``). ``stage`` is where the run
    writes; :meth:`commit` moves everything into ``out_dir``.

    Raises (on entry):
        OutputError: another process holds ``out_dir``'s lock, or a file hybrid did not write
            (or an input of this run) stands where an output would go.
    """

    def __init__(self, out_dir: str | Path, patterns: Iterable[str],
                 inputs: Iterable[str | Path | None] = (), command: str = "") -> None:
        self.out_dir = Path(out_dir)
        self.command = command  # another command's files in the same folder are not stale here
        self.patterns = tuple(patterns)
        # the run's own input files (--config, --checkpoint): never outputs, even if listed
        self.inputs = {Path(p).resolve() for p in inputs if p is not None}
        self.stage: Path | None = None
        self._lock_fd: int | None = None

    def declared(self, rel: str) -> bool:
        return any(fnmatch.fnmatchcase(rel, p) for p in self.patterns)

    def _existing(self) -> list[str]:
        """Files in ``out_dir`` that this command would write (its staging folders aside)."""
        found = []
        for p in self.out_dir.rglob("*"):
            rel = p.relative_to(self.out_dir).as_posix()
            if rel.startswith(STAGE_PREFIX) or not (p.is_file() or p.is_symlink()):
                continue
            if self.declared(rel):
                found.append(rel)
        return found

    def __enter__(self) -> "RunOutputs":
        import shutil

        self._lock_fd = acquire_lock(self.out_dir)
        try:
            owned = _manifest(self.out_dir)
            for rel in self._existing():
                target = self.out_dir / rel
                if target.resolve() in self.inputs:
                    raise OutputError(f"{target}: an input of this run would be replaced by its "
                                      "output of the same name; move it or choose another --out")
                if rel not in owned or owned[rel][:2] != _stat(target):
                    why = (f"not in {MANIFEST}" if rel not in owned else "changed since hybrid wrote it")
                    raise OutputError(f"{target}: not written by hybrid ({why}); it would be "
                                      "replaced by this run's output: move it or choose another --out")
            for old in self.out_dir.glob(STAGE_PREFIX + "*"):  # a killed run's staging folder
                shutil.rmtree(old, ignore_errors=True)
            self.stage = Path(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=self.out_dir))
        except BaseException:
            self._release()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        import shutil

        if self.stage is not None:
            shutil.rmtree(self.stage, ignore_errors=True)
        self._release()

    def _release(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def final(self, staged: Path) -> Path:
        """Where a file written under ``stage`` lands after :meth:`commit`."""
        return self.out_dir / Path(staged).relative_to(self.stage)

    def commit(self) -> list[Path]:
        """Move the staged files into ``out_dir``; remove this command's files of the earlier
        run that this one did not write. Ctrl-C waits until the moves are done."""
        import signal
        import threading

        new = {p.relative_to(self.stage).as_posix() for p in self.stage.rglob("*") if p.is_file()}
        unknown = sorted(r for r in new if not self.declared(r))
        if unknown:  # a programming error, not a user's: keep the traceback
            raise RuntimeError(f"RunOutputs: {unknown[0]} is not among the declared outputs")
        deferred: list[object] = []
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, lambda *a: deferred.append(a)) if main else None
        try:
            old = _manifest(self.out_dir)
            # size and mtime survive the rename: the record identifies the file we wrote
            written = {rel: _stat(self.stage / rel) + [self.command] for rel in new}
            _write_manifest(self.out_dir, {**old, **written})  # both sets stay ours if cut short
            for rel in sorted(new):
                target = self.out_dir / rel
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(self.stage / rel, target)
            stale = {r for r in set(old) - new if self.declared(r) and old[r][2:] == [self.command]}
            for rel in sorted(stale):
                path = self.out_dir / rel
                if path.is_file() and old[rel][:2] == _stat(path):
                    path.unlink()  # a file changed since hybrid wrote it is the user's now: kept
            _write_manifest(self.out_dir, {**{r: v for r, v in old.items() if r not in stale}, **written})
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)
        if deferred:
            raise KeyboardInterrupt
        return [self.out_dir / rel for rel in sorted(new)]
