"""A recording as sensor messages in time order (what a live system would receive): a Boreas
folder (:class:`hybrid.data.sequence.BoreasSequence`) or a bag read in place
(:class:`hybrid.ros.bag.BagRecording`), which share the reader interface used here.

Every IMU sample (body frame), GNSS fix, radar scan and camera image of the sequence, in time
order; ties: IMU, GNSS, radar, camera. Scans and images are decoded one at a time as the
iteration reaches them. An unreadable radar scan or camera image is skipped (logged), as a live
system would lose the message: a lost scan is a dropped scan, a lost image leaves its stamps
camera-invalid. Ground truth is never read.
"""
from __future__ import annotations

import logging
from typing import Iterator

import numpy as np

from graphs.types import GnssFix
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import DataError
from hybrid.messages import CameraMessage, GnssMessage, ImuMessage, Message, RadarMessage

log = logging.getLogger(__name__)

IMU, GNSS, RADAR, CAMERA = range(4)  # message kinds in their tie order


class BoreasSource:
    """The messages of ``seq`` (see the module docstring).

    Args:
        seq: the recording.
        gnss_fixes: the fixes to send (empty: none).
        camera: send the camera images (False: a front end that reads no camera).
    """

    def __init__(self, seq: BoreasSequence, gnss_fixes: list[GnssFix] = (), camera: bool = True) -> None:
        self.seq = seq
        self.gnss_fixes = list(gnss_fixes)
        self.camera = camera
        self.radar_skipped = 0  # scans that did not decode or were blank (counted as iterated)
        self.calibration = seq.calib

    def order(self) -> list[tuple[int, int, int]]:
        """``(t_us, kind, index)`` of every message in time order."""
        seq = self.seq
        n_imu = len(seq.imu_body())
        parts = [np.stack([seq.imu_body().t_us, np.full(n_imu, IMU), np.arange(n_imu)], axis=1)]
        if self.gnss_fixes:
            parts.append(np.array([[f.t_us, GNSS, k] for k, f in enumerate(self.gnss_fixes)], np.int64))
        r = seq.radar_stamps_us
        parts.append(np.stack([r, np.full(len(r), RADAR), np.arange(len(r))], axis=1))
        if self.camera:
            c = seq.camera_stamps_us
            parts.append(np.stack([c, np.full(len(c), CAMERA), np.arange(len(c))], axis=1))
        msgs = np.concatenate(parts).astype(np.int64)
        order = np.lexsort((msgs[:, 2], msgs[:, 1], msgs[:, 0]))
        return [tuple(int(v) for v in m) for m in msgs[order]]

    def __iter__(self) -> Iterator[Message]:
        seq, imu = self.seq, self.seq.imu_body()
        for t_us, kind, k in self.order():
            if kind == IMU:
                yield ImuMessage(t_us, imu.omega[k], imu.acc[k])
            elif kind == GNSS:
                f = self.gnss_fixes[k]
                yield GnssMessage(t_us, f.pos_enu, f.sigma_m)
            elif kind == RADAR:
                try:
                    scan = seq.load_radar(k)
                except DataError as err:  # an unreadable scan is a dropped scan
                    log.warning("%s: radar scan %d unusable, skipped: %s", seq.name, k, err)
                    self.radar_skipped += 1
                    continue
                yield RadarMessage(t_us, scan)
            else:
                try:
                    rgb = seq.load_camera(k)
                except DataError as err:
                    log.warning("%s: camera image %d unusable, skipped: %s", seq.name, k, err)
                    continue
                yield CameraMessage(t_us, rgb)
