"""A real-radar recording (:mod:`hybrid.data.layouts`: Boreas / Boreas-RT, Oxford, MulRan,
RADIATE) as sensor messages: its scans in stamp order, nothing else (these recordings carry no
IMU, camera or calibration). A scan that does not decode is skipped with one warning, as a live
system loses a message. ``hybrid run-sequence DIR`` runs such a recording radar-only
(:mod:`hybrid.engine.radar_only`); a user with the vehicle's own IMU merges its messages with
these (any time-ordered interleaving) and pushes both into :class:`hybrid.Estimator`.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Iterator

from hybrid.data.layouts import open_recording
from hybrid.data.layouts.base import RadarRecording
from hybrid.errors import DataError, SyncError
from hybrid.messages import RadarMessage

log = logging.getLogger(__name__)


class LayoutSource:
    """The scans of ``recording`` (a :class:`RadarRecording`, or a folder and an optional layout
    name, read with :func:`hybrid.data.layouts.open_recording`) as :class:`RadarMessage`\\ s.

    Raises:
        DataError: a folder that matches no layout (one line naming what is missing).
    """

    def __init__(self, recording: RadarRecording | str | Path, layout: str | None = None) -> None:
        self.recording = recording if isinstance(recording, RadarRecording) else open_recording(recording, layout)
        self.radar_skipped = 0

    def __iter__(self) -> Iterator[RadarMessage]:
        rec = self.recording
        for i in range(len(rec)):
            try:
                scan = rec.load(i)
            except (DataError, SyncError) as err:  # a lost scan
                log.warning("%s: radar scan %d unusable, skipped: %s", rec.root, i, err)
                self.radar_skipped += 1
                continue
            yield RadarMessage(int(rec.stamps_us[i]), scan)
