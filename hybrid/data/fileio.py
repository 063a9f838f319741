"""File-boundary helpers of the Boreas reader: atomic writes, stamps, numeric CSV tables.

Stamps (ARCHITECTURE.md): int64 microseconds inside the project. Boreas files carry 16-digit
microsecond stamps (file names, most CSVs) or 19-digit nanosecond stamps (some pose CSVs); the
digit count decides the scale (<= 16 digits: µs, 19: ns truncated to µs, as ``poses.py`` does),
here and nowhere else in the sensor readers.
"""
from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

from hybrid.constants import MAX_STAMP_US, MIN_STAMP_US
from hybrid.errors import DataError, SyncError

US_DIGITS = 16
NS_DIGITS = 19


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically: a temp file in the same folder, then
    ``os.replace``. A reader never sees a half-written file, and a crash leaves the old file (if
    any) intact."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temp file in the same folder and ``os.replace``."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the file normal permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def decode_png(path: Path, sensor: str, item: str) -> np.ndarray:
    """Read and decode a PNG as stored (``cv2.IMREAD_UNCHANGED``); shared by the radar and camera
    readers.

    Raises:
        DataError: unreadable, empty, corrupt or truncated file (names the file and sensor).
    """
    import cv2

    try:
        raw = np.fromfile(path, dtype=np.uint8)
    except OSError as err:
        raise DataError(f"{sensor} {item} not readable: {path}: {err}") from err
    img = cv2.imdecode(raw, cv2.IMREAD_UNCHANGED) if raw.size else None
    if img is None:
        raise DataError(f"{path}: corrupt or truncated {sensor} PNG ({raw.size} bytes)")
    return img


def decode_image_source(source: "str | Path | bytes | bytearray | memoryview | np.ndarray",
                        sensor: str, item: str) -> tuple[np.ndarray, str]:
    """An image given as a file path, encoded bytes (PNG, JPEG: a ROS ``CompressedImage``) or an
    already decoded array -> (decoded array as stored, a name for error messages).

    Raises:
        DataError: unreadable file, or bytes that do not decode (names the source and sensor).
    """
    import cv2

    if isinstance(source, np.ndarray):
        return source, f"{sensor} {item} array"
    if isinstance(source, (bytes, bytearray, memoryview)):
        raw = np.frombuffer(source, dtype=np.uint8)
        img = cv2.imdecode(raw, cv2.IMREAD_UNCHANGED) if raw.size else None
        where = f"{sensor} {item} bytes"
        if img is None:
            raise DataError(f"{where}: corrupt or truncated encoded image ({raw.size} bytes)")
        return img, where
    path = Path(source)
    return decode_png(path, sensor, item), str(path)


def format_stamp(t_us: int, stamp_digits: int = US_DIGITS) -> str:
    """int64 µs -> the file text: 16-digit µs or 19-digit ns (µs * 1000)."""
    if stamp_digits == US_DIGITS:
        return str(int(t_us))
    if stamp_digits == NS_DIGITS:
        return str(int(t_us) * 1000)
    raise ValueError(f"stamp_digits must be {US_DIGITS} or {NS_DIGITS}, got {stamp_digits}")


def parse_stamps_us(fields: np.ndarray, path: Path, line_numbers: np.ndarray) -> np.ndarray:
    """Integer stamp strings (N,) -> int64 µs (N,), scaled by digit count.

    Raises:
        DataError: a field is not a 16-digit µs or 19-digit ns integer (names file and line).
    """
    fields = np.char.strip(np.asarray(fields, dtype=str))
    digits = np.char.isdigit(fields)
    lengths = np.char.str_len(np.char.lstrip(fields, "0"))
    bad = ~digits | ((lengths > US_DIGITS) & (lengths != NS_DIGITS))
    if np.any(bad):
        i = int(np.argmax(bad))
        raise DataError(
            f"{path}:{int(line_numbers[i])}: stamp {str(fields[i])!r} is not an integer of <= 16 "
            f"digits (µs) or 19 digits (ns)")
    too_big = np.array([int(f) > np.iinfo(np.int64).max for f in fields[lengths == NS_DIGITS]])
    if too_big.any():
        i = int(np.nonzero(lengths == NS_DIGITS)[0][np.argmax(too_big)])
        raise DataError(f"{path}:{int(line_numbers[i])}: stamp {str(fields[i])!r} exceeds int64 ns")
    stamps = fields.astype(np.int64)
    return np.where(lengths == NS_DIGITS, stamps // 1000, stamps).astype(np.int64)


def check_increasing(t_us: np.ndarray, path: Path, line_numbers: np.ndarray, what: str) -> None:
    """Raise SyncError naming the line where ``t_us`` stops being strictly increasing."""
    if len(t_us) < 2:
        return
    step = np.diff(t_us)
    bad = step <= 0
    if np.any(bad):
        i = int(np.argmax(bad)) + 1
        kind = "duplicate" if step[i - 1] == 0 else "non-monotonic"
        raise SyncError(
            f"{path}:{int(line_numbers[i])}: {kind} {what} stamp {int(t_us[i])} µs after "
            f"{int(t_us[i - 1])} µs (expected strictly increasing)")


def read_numeric_csv(path: str | Path, header: tuple[str, ...], sensor: str,
                     allow_empty: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Read a Boreas CSV whose first column is a stamp and the others floats.

    Returns:
        ``t_us`` (N,) int64 strictly increasing and ``values`` (N, len(header) - 1) float64, finite.

    Raises:
        DataError: missing/unreadable file, wrong header, wrong column count, non-numeric field,
            NaN/inf, empty table (unless ``allow_empty``) — naming the file and 1-based line.
        SyncError: non-monotonic or duplicate stamps (file and line).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{sensor} file not found: {path}")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise DataError(f"{path}: cannot read {sensor} file: {err}") from err
    lines = text.splitlines()
    if not lines:
        raise DataError(f"{path}: empty {sensor} file, expected header {','.join(header)}")
    found = tuple(h.strip() for h in lines[0].lstrip("\ufeff").split(","))
    if found != header:
        raise DataError(f"{path}:1: wrong {sensor} header {lines[0]!r}, expected {','.join(header)!r}")
    ncol = len(header)
    fast = _read_numeric_fast(lines[1:], ncol)
    if fast is not None:
        return fast
    # Slow path: parse row by row to name the first bad line (or an allowed empty table).
    rows: list[list[str]] = []
    numbers: list[int] = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split(",")
        if len(parts) != ncol:
            raise DataError(f"{path}:{lineno}: expected {ncol} comma-separated columns "
                            f"({','.join(header)}), found {len(parts)}")
        rows.append(parts)
        numbers.append(lineno)
    line_numbers = np.asarray(numbers, dtype=np.int64)
    if not rows:
        if allow_empty:
            return np.zeros(0, np.int64), np.zeros((0, ncol - 1))
        raise DataError(f"{path}: {sensor} file has a header but no data rows")
    table = np.asarray(rows, dtype=str)
    t_us = parse_stamps_us(table[:, 0], path, line_numbers)
    try:
        values = np.char.strip(table[:, 1:]).astype(np.float64)
    except ValueError:
        for r, row in enumerate(table[:, 1:]):
            for c, field in enumerate(row):
                try:
                    float(field)
                except ValueError as err:
                    raise DataError(f"{path}:{int(line_numbers[r])}: column {header[c + 1]} is "
                                    f"not a number: {field.strip()!r}") from err
        raise  # pragma: no cover - numpy and float() disagree
    finite = np.isfinite(values)
    if not np.all(finite):
        r, c = np.argwhere(~finite)[0]
        raise DataError(f"{path}:{int(line_numbers[r])}: column {header[c + 1]} is "
                        f"{values[r, c]} (expected a finite number)")
    check_increasing(t_us, path, line_numbers, sensor)
    return t_us, values


def _read_numeric_fast(rows: list[str], ncol: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Vectorised read of a well-formed table (numpy's C parser), or None if anything is off.

    Only the happy path lives here; whenever the file has a defect (or no rows) the caller's
    row-by-row parser runs and reports the defect with its line number.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # "input contained no data" -> slow path
            values = np.loadtxt(rows, delimiter=",", dtype=np.float64, comments=None, ndmin=2)
            stamps = np.loadtxt(rows, delimiter=",", usecols=0, dtype=np.int64, comments=None,
                                ndmin=1)
    except (ValueError, UserWarning, OverflowError):
        return None
    if values.shape[1] != ncol or len(stamps) != len(values) or not np.all(np.isfinite(values[:, 1:])):
        return None
    # Stamps: <= 16 digits are µs, 19 digits are ns (same rule as parse_stamps_us).
    is_us = (stamps >= 0) & (stamps < 10**US_DIGITS)
    is_ns = (stamps >= 10 ** (NS_DIGITS - 1)) & (stamps <= np.iinfo(np.int64).max)
    if not np.all(is_us | is_ns):
        return None
    t_us = np.where(is_ns, stamps // 1000, stamps).astype(np.int64)
    if len(t_us) > 1 and np.any(np.diff(t_us) <= 0):
        return None
    return t_us, np.ascontiguousarray(values[:, 1:])


def format_csv(header: tuple[str, ...], t_us: np.ndarray, values: np.ndarray,
               stamp_digits: int = US_DIGITS) -> str:
    """CSV text of a stamp column plus float columns; floats as ``repr`` (exact round trip)."""
    lines = [",".join(header)]
    for t, row in zip(np.asarray(t_us, dtype=np.int64), np.asarray(values, dtype=np.float64)):
        lines.append(",".join([format_stamp(int(t), stamp_digits)] + [repr(float(v)) for v in row]))
    return "\n".join(lines) + "\n"


def stamp_from_filename(path: Path) -> int:
    """``<16-digit µs>.<ext>`` -> int µs (19-digit ns names are scaled).

    Raises:
        DataError: the file name is not a 16/19-digit stamp.
    """
    stem = path.stem
    if not stem.isdigit() or len(stem) not in (US_DIGITS, NS_DIGITS):
        raise DataError(f"{path}: file name is not a 16-digit µs timestamp (e.g. "
                        f"1628184886551599.png)")
    return int(stem) // 1000 if len(stem) == NS_DIGITS else int(stem)


def _where(path: Path, row: int) -> str:
    """``path:line`` of data row ``row`` of a CSV (the readers skip the header and blank
    lines); just ``path`` for a folder (stamps from file names)."""
    if not path.is_file():
        return str(path)
    lines = [i for i, line in enumerate(path.read_text().splitlines()[1:], start=2) if line.strip()]
    return f"{path}:{lines[row] if row < len(lines) else row + 2}"


def check_stamp_range(path: str | Path, t_us: np.ndarray, sensor: str) -> None:
    """Stamps within ``MIN_STAMP_US .. MAX_STAMP_US`` (0 .. 2100-01-01 in µs since the epoch).

    Raises:
        DataError: names the file, the line and the stamp.
    """
    t_us = np.asarray(t_us)
    bad = (t_us < MIN_STAMP_US) | (t_us > MAX_STAMP_US)
    if np.any(bad):
        r = int(np.argmax(bad))
        raise DataError(f"{_where(Path(path), r)}: {sensor} stamp {int(t_us[r])} µs is not "
                        f"in {MIN_STAMP_US}..{MAX_STAMP_US} µs (0 .. the year 2100 since the epoch): "
                        "a unit mistake or a corrupt row")


def check_value_range(path: str | Path, values: np.ndarray, columns: dict[str, int],
                      max_abs: float, unit: str, sensor: str) -> None:
    """``|values[:, c]| <= max_abs`` for each named column ``{name: index}``.

    Raises:
        DataError: names the file, line, column and the physical limit.
    """
    for name, c in columns.items():
        bad = ~(np.abs(values[:, c]) <= max_abs)
        if np.any(bad):
            r = int(np.argmax(bad))
            raise DataError(f"{_where(Path(path), r)}: {sensor} {name} = {values[r, c]:.6g} {unit} "
                            f"is outside the plausible range +-{max_abs:.6g} {unit}")


# --- text files that travel inside another container -------------------------------------------

class CarriedPath:
    """A text file carried inside another container (a ROS bag's ``ros.files_topic``), read
    through the same readers as a file on disk: the few ``Path`` operations they use (``/``,
    ``parent``, ``name``, ``is_file``, ``is_dir``, ``read_text``). Messages name it
    ``<container>[<relative path>]``.

    Args:
        container: what carries the files (the bag's path), for messages.
        texts: relative POSIX path -> text of every carried file.
        rel: this path, relative to the container's root ("" for the root).
    """

    def __init__(self, container: str | Path, texts: dict[str, str], rel: str = "") -> None:
        self.container, self.texts, self.rel = str(container), texts, rel.strip("/")

    def __truediv__(self, other: str | Path) -> "CarriedPath":
        rel = f"{self.rel}/{other}" if self.rel else str(other)
        return CarriedPath(self.container, self.texts, rel)

    @property
    def parent(self) -> "CarriedPath":
        return CarriedPath(self.container, self.texts, self.rel.rpartition("/")[0])

    @property
    def name(self) -> str:
        return self.rel.rpartition("/")[2]

    def is_file(self) -> bool:
        return self.rel in self.texts

    def is_dir(self) -> bool:
        return self.rel == "" or any(k.startswith(self.rel + "/") for k in self.texts)

    def read_text(self, encoding: str = "utf-8") -> str:
        if self.rel not in self.texts:
            raise FileNotFoundError(str(self))
        return self.texts[self.rel]

    def __str__(self) -> str:
        return f"{self.container}[{self.rel}]"

    def __repr__(self) -> str:
        return f"CarriedPath({self!s})"


def as_path(path: "str | Path | CarriedPath") -> "Path | CarriedPath":
    """``path`` as the readers use it: a carried file as it is, anything else as a ``Path``."""
    return path if isinstance(path, CarriedPath) else Path(path)
