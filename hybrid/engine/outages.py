"""One log line per sensor outage of the streaming engine: when the camera or the IMU goes
missing over a radar frame, and (the camera) when it is back; nothing per frame in between."""
from __future__ import annotations

import logging

log = logging.getLogger(__name__)


class OutageLog:
    """Whether the camera and the IMU are out, and the lines that say when that changes.

    Args:
        uses_camera: the front end reads the camera (else its absence is never reported).
        max_camera_offset_s: ``data.max_camera_offset_s`` (for the message).
        imu_max_gap_s: ``graph.imu_max_gap_s`` (for the message).
    """

    def __init__(self, uses_camera: bool, max_camera_offset_s: float, imu_max_gap_s: float) -> None:
        self.uses_camera = uses_camera
        self.max_camera_offset_s, self.imu_max_gap_s = max_camera_offset_s, imu_max_gap_s
        self.camera_out = False
        self.imu_gap_out = False

    def camera(self, ok: bool, t0_us: int, t1_us: int) -> None:
        if not self.uses_camera:
            return
        if not ok and not self.camera_out:
            log.warning("camera missing for the radar frame [%d, %d] us (no image within %.3f s "
                        "of a radar stamp): the network runs with the camera flagged missing "
                        "until it is back", t0_us, t1_us, self.max_camera_offset_s)
        elif ok and self.camera_out:
            log.info("camera back at the radar frame [%d, %d] us", t0_us, t1_us)
        self.camera_out = not ok

    def imu_gap(self, gap: bool, radar_yaw: bool, t0_us: int, t1_us: int) -> None:
        if gap and not self.imu_gap_out:
            log.warning("IMU gap (> %.3f s) inside the radar interval [%d, %d] us: the IMU factor "
                        "is replaced by the graph's gap bridge%s", self.imu_max_gap_s,
                        t0_us, t1_us, "; the radar's own yaw carries the rotation until the IMU "
                        "is back" if radar_yaw else "")
        self.imu_gap_out = gap
