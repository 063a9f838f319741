"""The ``ros:`` config section: bag topics, frame ids and the UTM zone of NavSatFix fixes."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RosConfig:
    """Where each sensor is in a bag (``--set ros.imu_topic=/my/imu`` etc.).

    The camera topic may hold ``sensor_msgs/Image`` (rgb8, bgr8, mono8) or
    ``sensor_msgs/CompressedImage`` (png, jpeg): the reader decides by the topic's type. The radar
    topic holds ``sensor_msgs/Image`` mono8 with the Boreas polar layout, one row per azimuth
    (8 bytes stamp, 2 bytes encoder count, valid flag, power per bin). ``files_topic`` carries,
    as ``std_msgs/String`` messages ``"<relative path>\\n<text>"``, the sequence files that have no
    ROS message type (ground-truth pose CSVs, calibration, ``metadata.yaml``).
    """

    imu_topic: str = "/imu/data"
    camera_topic: str = "/camera/image"
    radar_topic: str = "/radar/polar"
    gnss_topic: str = "/gnss/fix"
    files_topic: str = "/boreas/files"
    odometry_topic: str = "/hybrid/odometry"
    world_frame_id: str = "enu"
    body_frame_id: str = "applanix"
    imu_frame_id: str = "imu"
    camera_frame_id: str = "camera"
    radar_frame_id: str = "radar"
    gnss_frame_id: str = "gnss"
    utm_zone: int = 17  # Boreas (Toronto) positions are UTM 17 north
    utm_north: bool = True
    camera_compressed: bool = False  # export-bag: CompressedImage (png) instead of Image (rgb8)

    def __post_init__(self) -> None:
        if not 1 <= self.utm_zone <= 60:
            raise ValueError(f"RosConfig.utm_zone must be 1..60, got {self.utm_zone}")
        topics = [self.imu_topic, self.camera_topic, self.radar_topic, self.gnss_topic,
                  self.files_topic, self.odometry_topic]
        if len(set(topics)) != len(topics) or not all(t.startswith("/") for t in topics):
            raise ValueError(f"RosConfig topics must be distinct and start with '/', got {topics}")
