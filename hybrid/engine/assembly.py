"""Frame assembly of the streaming engine: message buffers -> radar intervals ready to process.

Pushed messages wait here until a radar interval ``(k-1, k)`` has its inputs:

* IMU: a sample at or after ``t_k`` has arrived (the IMU stream is the clock);
* camera (when the model uses it): the image of each radar stamp is known: an image stamped
  ``>= t_k`` arrived, or the IMU passed ``t_k + max_camera_offset_s + camera_latency_s``. The
  image of a stamp is chosen by the reader's rule (:func:`hybrid.data.frames.camera_for_stamp`),
  once per stamp, so the two frames sharing a stamp see the same image and flag.

An interval whose scans lie farther apart than ``max_gap_radar_s`` is a gap
(:func:`hybrid.data.frames.spans_radar_gap`, the reader's rule). Buffers keep only what a
pending interval can still need (:meth:`FrameAssembler.trim`), so memory stays bounded.
"""
from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from graphs.types import GnssFix, ImuSamples
from hybrid.constants import US_PER_S
from hybrid.data.config import DataConfig
from hybrid.data.frames import camera_for_stamp, spans_radar_gap
from hybrid.data.imu import ImuData, ImuFrame
from hybrid.errors import SyncError

log = logging.getLogger(__name__)


@dataclass
class Interval:
    """A radar interval waiting for its inputs: a network frame, or a gap (IMU only)."""

    t0_us: int
    t1_us: int
    radar0: Optional[np.ndarray]  # the scans as the front end prepared them (a network's
    radar1: Optional[np.ndarray]  # (P, P) float32 cartesian images)
    gap: bool
    scan0: Any = None  # the scans as pushed (a polar RadarScan or a cartesian image): what the
    scan1: Any = None  # radar's own yaw reads over an IMU gap (hybrid.engine.radar_yaw)


@dataclass
class CameraChoice:
    """The camera image chosen for one radar stamp."""

    rgb: Optional[np.ndarray]  # (H, W, 3) uint8 at the network size, or None
    ok: bool  # closest image within max_camera_offset_s


class FrameAssembler:
    """Buffers of IMU samples, camera images, GNSS fixes and radar intervals (body frame).

    Args:
        data_cfg: the reader's settings (gap bound, camera offset).
        uses_camera: the model reads the camera (else images are not kept, intervals do not
            wait for them).
        imu_gravity_included: the buffered ``acc_b`` includes gravity.
        camera_latency_s, max_pending_s: see :class:`hybrid.engine.estimator.EstimatorOptions`.
    """

    def __init__(self, data_cfg: DataConfig, uses_camera: bool, imu_gravity_included: bool,
                 camera_latency_s: float, max_pending_s: float) -> None:
        self.data_cfg = data_cfg
        self.uses_camera = uses_camera
        self.imu_gravity_included = imu_gravity_included
        self.camera_latency_s = camera_latency_s
        self.max_pending_s = max_pending_s
        # IMU buffer (body frame): stamps [us], omega [rad/s], acc [m/s^2]
        self._imu_t: deque[int] = deque()
        self._imu_w: deque[np.ndarray] = deque()
        self._imu_a: deque[np.ndarray] = deque()
        # camera buffer: stamps and images at the network size
        self._cam_t: deque[int] = deque()
        self._cam_img: deque[np.ndarray] = deque()
        self._cam_choice: dict[int, CameraChoice] = {}
        self.gnss: deque[GnssFix] = deque()
        self.last_t: dict[str, Optional[int]] = {"IMU": None, "radar": None, "camera": None, "GNSS": None}
        self._prev_radar: Optional[tuple[int, np.ndarray, Any]] = None
        self.pending: deque[Interval] = deque()
        self.flushing = False

    # ------------------------------------------------------------------------------ messages

    def check_order(self, sensor: str, t_us: int) -> None:
        """Raises SyncError unless ``t_us`` is after the sensor's previous stamp."""
        last = self.last_t[sensor]
        if last is not None and t_us <= last:
            what = "duplicate" if t_us == last else "out-of-order"
            raise SyncError(f"{sensor}: {what} stamp t={t_us} us after t={last} us (push each "
                            "sensor's messages in strictly increasing time order)")

    def add_imu(self, t_us: int, omega_b: np.ndarray, acc_b: np.ndarray) -> None:
        self.last_t["IMU"] = t_us
        self._imu_t.append(t_us)
        self._imu_w.append(omega_b)
        self._imu_a.append(acc_b)

    def add_radar(self, t_us: int, img: np.ndarray, scan: Any = None) -> None:
        """A scan as the front end prepared it (``img``) and as it was pushed (``scan``): closes
        the interval from the previous scan (a gap when the scans lie farther apart than
        ``max_gap_radar_s``).

        Raises:
            SyncError: the oldest pending interval waited more than ``max_pending_s``.
        """
        pending_s = (t_us - self.pending[0].t0_us) / US_PER_S if self.pending else 0.0
        if pending_s > self.max_pending_s:
            raise SyncError(f"radar scan at t={t_us} us: {len(self.pending)} radar frame(s) "
                            f"({pending_s:.2f} s) still wait for IMU up to t={self.pending[0].t1_us} us "
                            f"(latest IMU t={self.last_t['IMU']} us, max_pending_s "
                            f"{self.max_pending_s} s); push IMU in time order")
        self.last_t["radar"] = t_us
        if self._prev_radar is not None:
            t_prev, img_prev, scan_prev = self._prev_radar
            gap = bool(spans_radar_gap(t_prev, t_us, self.data_cfg.max_gap_radar_s))
            self.pending.append(Interval(t_prev, t_us, img_prev, img, gap, scan_prev, scan))
        self._prev_radar = (t_us, img, scan)

    def add_camera(self, t_us: int, img: Optional[np.ndarray]) -> None:
        """An image at the network size (None: the model does not read the camera)."""
        self.last_t["camera"] = t_us
        if img is not None:
            self._cam_t.append(t_us)
            self._cam_img.append(img)

    def add_gnss(self, fix: Optional[GnssFix], t_us: int) -> None:
        """A fix to attach (None: GNSS is not used; only the stamp order is kept)."""
        self.last_t["GNSS"] = t_us
        if fix is not None:
            self.gnss.append(fix)

    def sizes(self) -> dict[str, int]:
        return {"imu": len(self._imu_t), "camera": len(self._cam_t), "gnss": len(self.gnss),
                "pending": len(self.pending)}

    # ---------------------------------------------------------------------------- readiness

    def imu_clock(self) -> Optional[int]:
        return self._imu_t[-1] if self._imu_t else None

    def choose_camera(self, t_us: int) -> Optional[CameraChoice]:
        """The camera image of radar stamp ``t_us`` once it is known, else None (wait): known
        when an image stamped at or after ``t_us`` arrived (later ones are farther), or the IMU
        clock passed ``t_us + max_camera_offset_s + camera_latency_s`` (later ones would be out
        of the offset).
        The choice itself is the reader's rule, :func:`hybrid.data.frames.camera_for_stamp`."""
        if t_us in self._cam_choice:
            return self._cam_choice[t_us]
        offset_us = (self.data_cfg.max_camera_offset_s + self.camera_latency_s) * US_PER_S
        stamps = self._cam_t
        last = stamps[-1] if stamps else None
        if not self.flushing and not (last is not None and last >= t_us):
            clock = self.imu_clock()
            if clock is None or clock <= t_us + offset_us:
                return None
        choice = CameraChoice(None, False)
        if stamps:
            arr = np.fromiter(stamps, dtype=np.int64, count=len(stamps))
            k = camera_for_stamp(arr, t_us, self.data_cfg.max_camera_offset_s)
            if k is not None:
                choice = CameraChoice(self._cam_img[k], True)
        self._cam_choice[t_us] = choice
        return choice

    def ready(self, iv: Interval) -> bool:
        """Whether ``iv`` has its IMU (and, for a network frame, both camera choices)."""
        clock = self.imu_clock()
        if clock is None or clock < iv.t1_us:
            return False
        if iv.gap or not self.uses_camera:
            return True
        return self.choose_camera(iv.t0_us) is not None and self.choose_camera(iv.t1_us) is not None

    # ------------------------------------------------------------------------------- inputs

    def imu_data(self) -> ImuData:
        """The buffered IMU samples (body frame)."""
        return ImuData(np.fromiter(self._imu_t, dtype=np.int64, count=len(self._imu_t)),
                       np.array(self._imu_w), np.array(self._imu_a), ImuFrame.APPLANIX,
                       self.imu_gravity_included)

    def gnss_for(self, t0_us: int, t1_us: int, first: bool, started: bool) -> list[GnssFix]:
        """The buffered fixes of ``(t0, t1]`` (``[t0, t1]`` for the ``first`` frame); older ones
        are dropped (logged when the graph had ``started``)."""
        fixes = []
        while self.gnss and self.gnss[0].t_us <= t1_us:
            fix = self.gnss.popleft()
            if fix.t_us > t0_us or (first and fix.t_us == t0_us):
                fixes.append(fix)
            elif started:
                log.warning("GNSS fix at t=%d us arrived after the state at t=%d us was added: "
                            "dropped", fix.t_us, t0_us)
        return fixes

    # ------------------------------------------------------------------------------- memory

    def trim(self) -> None:
        """Drop IMU samples, camera images and choices older than any pending frame needs."""
        if self.pending:
            t_need = self.pending[0].t0_us
        elif self._prev_radar is not None:
            t_need = self._prev_radar[0]
        else:
            return
        # IMU: keep the last sample at or before t_need.
        while len(self._imu_t) >= 2 and self._imu_t[1] <= t_need:
            self._imu_t.popleft()
            self._imu_w.popleft()
            self._imu_a.popleft()
        # Camera: keep the last image at or before t_need (the closest image may lie before it).
        while len(self._cam_t) >= 2 and self._cam_t[1] <= t_need:
            self._cam_t.popleft()
            self._cam_img.popleft()
        for t in [t for t in self._cam_choice if t < t_need]:
            del self._cam_choice[t]
        # GNSS: fixes before the oldest interval can no longer be attached.
        while self.gnss and self.gnss[0].t_us < t_need:
            log.debug("GNSS fix at t=%d us before the state at t=%d us: dropped",
                      self.gnss.popleft().t_us, t_need)


def imu_samples(imu: ImuData, t0_us: int, t1_us: int) -> ImuSamples:
    """The samples the preintegration of [t0, t1] needs (last at/before t0 .. first at/after t1)."""
    lo = max(int(np.searchsorted(imu.t_us, t0_us, side="right")) - 1, 0)
    hi = min(int(np.searchsorted(imu.t_us, t1_us, side="left")) + 1, len(imu))
    return ImuSamples(imu.t_us[lo:hi], imu.acc[lo:hi], imu.omega[lo:hi])


def has_imu_gap(samples: ImuSamples, t0_us: int, t1_us: int, max_gap_s: float) -> bool:
    """Whether the samples leave a step longer than ``max_gap_s`` inside ``[t0, t1]`` (or
    start after ``t0``): the graph then bridges the interval instead of preintegrating it."""
    inside = samples.t_us[(samples.t_us > t0_us) & (samples.t_us < t1_us)]
    edges = np.concatenate([[t0_us], inside, [t1_us]])
    first_ok = samples.t_us[0] <= t0_us
    return (not first_ok) or bool(np.any(np.diff(edges) > max_gap_s * US_PER_S))
