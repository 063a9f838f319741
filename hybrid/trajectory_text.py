"""The text-file boundary of trajectory files: reading lines from a path or a stream, splitting
them into the expected number of values (comments and blank lines skipped), numbers and stamps
checked with the source and line in every message, 12-value poses re-orthonormalised (SVD) to
undo text rounding, as pyboreas' ``enforce_orthog`` does, and exact number reprs on writing."""
from __future__ import annotations

import math
from pathlib import Path
from typing import IO, Iterator, Union

import numpy as np

from hybrid.data.poses import write_text_atomic
from hybrid.errors import DataError
from hybrid.geometry import make_pose, orthonormalize

Source = Union[str, Path, IO[str]]

N_POSE = 12  # upper 3x4 of a pose, row-major


def source_name(src: Source) -> str:
    """The path, or a stream's name, for messages."""
    return str(src) if isinstance(src, (str, Path)) else getattr(src, "name", "<stream>")


def read_lines(src: Source) -> list[str]:
    """The lines of a path (DataError when it cannot be read) or of a text stream."""
    if isinstance(src, (str, Path)):
        try:
            return Path(src).read_text(encoding="utf-8").splitlines()
        except FileNotFoundError as err:
            raise DataError(f"{src}: trajectory file not found") from err
        except (OSError, UnicodeDecodeError) as err:
            raise DataError(f"{src}: cannot read trajectory file: {err}") from err
    return src.read().splitlines()


def write_text(dst: Source, text: str) -> None:
    """``text`` to a path (atomically) or a stream."""
    if isinstance(dst, (str, Path)):
        write_text_atomic(dst, text)
    else:
        dst.write(text)


def rows(src: Source, n_values: int, fmt: str) -> Iterator[tuple[str, list[str]]]:
    """Yield ``(where, fields)`` for each non-blank, non-comment line with exactly ``n_values`` fields."""
    name = source_name(src)
    lines = read_lines(src)
    for lineno, line in enumerate(lines, start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        fields = text.replace(",", " ").split()
        where = f"{name}:{lineno}"
        if len(fields) != n_values:
            raise DataError(f"{where}: {fmt} line needs {n_values} values, found {len(fields)}")
        yield where, fields


def floats(fields: list[str], where: str) -> list[float]:
    """The fields as finite floats (DataError naming ``where`` otherwise)."""
    out = []
    for f in fields:
        try:
            v = float(f)
        except ValueError as err:
            raise DataError(f"{where}: non-numeric value {f!r}") from err
        if not math.isfinite(v):
            raise DataError(f"{where}: non-finite value {f!r}")
        out.append(v)
    return out


def stamp_us(field: str, where: str) -> int:
    """A non-negative integer stamp [us] (DataError naming ``where`` otherwise)."""
    if not field.isdigit():
        raise DataError(f"{where}: stamp must be a non-negative integer [us], found {field!r}")
    return int(field)


ORTHO_TOL = 1e-12  # max |R^T R - I| left untouched; beyond it the parsed rotation is re-orthonormalised


def poses_from_12(values: list[list[float]]) -> np.ndarray:
    """Rows of 12 values (upper 3x4, row-major) -> (N, 4, 4) poses with orthonormal rotations."""
    M = np.asarray(values, dtype=np.float64).reshape(-1, 3, 4)
    R = M[:, :, :3]
    err = np.max(np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)), axis=(1, 2))
    fix = err > ORTHO_TOL
    if np.any(fix):
        R = R.copy()
        R[fix] = orthonormalize(R[fix])
    return make_pose(R, M[:, :, 3])


def check_nonempty(n: int, src: Source) -> None:
    """DataError when a file held no poses."""
    if n == 0:
        raise DataError(f"{source_name(src)}: trajectory file holds no poses")


def fmt_float(x: float) -> str:
    return repr(float(x))  # shortest exact repr
