"""The ``hybrid`` command line: argparse only, one library call per subcommand.

Project errors (:class:`hybrid.errors.HybridError`) and file-system errors (``OSError``: a full
disk, no permission) become one line on stderr and exit code 2; anything else is a bug and
keeps its traceback. Argument values are checked by argparse types (exit 2, one line).

``parser.py`` holds the arguments of each subcommand, ``commands.py`` the call each makes,
``args.py`` what they share; :func:`main` runs one, with a warning shown once per cause.
"""
from __future__ import annotations

import logging
import sys
import warnings

from hybrid.cli.parser import build_parser
from hybrid.errors import HybridError

log = logging.getLogger("hybrid")


class _OncePerCause(logging.Filter):
    """Let each warning text through once; count the repeats (:meth:`summary`).

    The smoothed and the smoothed + GNSS trajectories, or a reader and the dataset that wraps
    it, report the same cause; a Python ``warnings`` warning (``py.warnings``) is compared by its
    message text, so a logged warning and the same text as a warning count as one cause.
    """

    def __init__(self) -> None:
        super().__init__()
        self.repeats: dict[str, int] = {}

    @staticmethod
    def _cause(record: logging.LogRecord) -> str:
        text = record.getMessage()
        if record.name == "py.warnings":  # "file:line: Category: message\n  source line"
            text = text.splitlines()[0].split("Warning: ", 1)[-1]
        return text

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING or record.levelno >= logging.ERROR:
            return True
        if hasattr(record, "once_shown"):  # the same record at a second handler
            return record.once_shown
        cause = self._cause(record)
        record.once_shown = cause not in self.repeats
        if record.once_shown:
            self.repeats[cause] = 0
        else:
            self.repeats[cause] += 1
        return record.once_shown

    def summary(self) -> str | None:
        n = sum(self.repeats.values())
        if not n:
            return None
        return f"{n} repeated warning(s) of {sum(1 for v in self.repeats.values() if v)} cause(s) not shown again"


def _one_line(text: str) -> str:
    """A message on one line (a wrapped library message keeps its parts, joined by ' | ')."""
    return " | ".join(line.strip() for line in text.splitlines() if line.strip())


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING if args.quiet else (logging.DEBUG if args.verbose else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    logging.captureWarnings(True)
    once = _OncePerCause()
    for handler in logging.getLogger().handlers:
        handler.addFilter(once)
    try:
        # Every warning reaches the once-per-cause filter (Python's own registry would drop the
        # repeats before they are counted, and keep state between in-process runs).
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            rc = args.func(args)
        if once.summary():
            log.info("%s", once.summary())
        return rc
    except HybridError as err:
        print(f"hybrid {args.command}: error: {_one_line(str(err))}", file=sys.stderr)
        return 2
    except OSError as err:  # the file system's answer (full disk, permissions): not a bug
        where = f": {err.filename}" if err.filename else ""
        print(f"hybrid {args.command}: error: {err.strerror or err}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hybrid {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        for handler in logging.getLogger().handlers:
            handler.removeFilter(once)

