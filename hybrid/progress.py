"""Progress of long loops: a bar on a terminal, a log line now and then otherwise.

tqdm draws only when its stream is a terminal (``disable=None``); a log file or a pipe gets one
line every :data:`LOG_EVERY_S` seconds instead of one per step.
"""
from __future__ import annotations

import logging
import sys
import time
from typing import Any, Iterable

log = logging.getLogger(__name__)

LOG_EVERY_S = 30.0  # seconds between progress lines when no bar is drawn


class Progress:
    """``with Progress(total, desc, enabled) as p: ... p.advance(n)``."""

    def __init__(self, total: int, desc: str, enabled: bool = True, unit: str = "frame") -> None:
        self.total, self.desc, self.unit, self.enabled = total, desc, unit, enabled
        self.done = 0
        self._bar = None
        self._t0 = self._last = 0.0

    def __enter__(self) -> "Progress":
        if self.enabled:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=self.desc, unit=self.unit, disable=None,
                             file=sys.stderr)
            if self._bar.disable:  # not a terminal: log lines instead
                self._bar = None
        self._t0 = self._last = time.monotonic()
        return self

    def advance(self, n: int = 1) -> None:
        if not self.enabled or n <= 0:
            return
        self.done += n
        if self._bar is not None:
            self._bar.update(n)
            return
        now = time.monotonic()
        if now - self._last >= LOG_EVERY_S:
            self._last = now
            log.info("%s: %d/%d %ss (%.0f s)", self.desc, self.done, self.total, self.unit, now - self._t0)

    def __exit__(self, *exc: Any) -> None:
        if self._bar is not None:
            self._bar.close()


def progress_iter(items: Iterable[Any], total: int, desc: str, enabled: bool = True,
                  unit: str = "item") -> Iterable[Any]:
    """``items`` with a :class:`Progress` advanced by one per item."""
    with Progress(total, desc, enabled, unit) as p:
        for item in items:
            yield item
            p.advance()
