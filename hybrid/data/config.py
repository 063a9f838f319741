"""Reader settings (owned by hybrid/data/).

Frame and gravity handling of the IMU is explicit here, never implicit (DESIGN §4):

* ``imu_file: imu_raw`` reads ``applanix/imu_raw.csv`` (raw IMU body frame, specific force with
  gravity, as the accelerometer measures it) and rotates it into the Applanix/body frame with
  ``Calibration.T_applanix_imu``.
* ``imu_file: imu`` reads ``applanix/imu.csv`` (already in the Applanix frame). In real Boreas its
  acceleration has gravity removed, hence ``imu_gravity: removed`` by default; the flag travels
  with the samples (``ImuData.gravity_included``) so the factor graph can pick g = 0.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass


class ImuFile(str, enum.Enum):
    """Which Boreas IMU file a sequence is read from."""

    IMU_RAW = "imu_raw"  # applanix/imu_raw.csv: raw IMU frame, gravity included
    IMU = "imu"  # applanix/imu.csv: Applanix frame, gravity per ``imu_gravity``


class ImuGravity(str, enum.Enum):
    """Whether the accelerations of ``applanix/imu.csv`` contain gravity."""

    INCLUDED = "included"
    REMOVED = "removed"


class PoseFrame(str, enum.Enum):
    """Frame in which the ground-truth relative pose (training target) is expressed."""

    RADAR = "radar"
    APPLANIX = "applanix"


@dataclass(frozen=True)
class DataConfig:
    """Settings of the Boreas reader, the estimation frames and the training dataset.

    Sizes: cartesian radar ``(radar_cart_px, radar_cart_px)`` at ``radar_cart_res_m`` m/px; camera
    resized to ``(camera_height, camera_width)``; ``imu_samples`` IMU samples per frame.
    Gaps [s]: consecutive stamps of a sensor further apart than ``max_gap_*_s`` form a gap
    (frames spanning a radar or IMU gap are dropped; a camera gap marks the camera invalid).
    """

    radar_cart_px: int = 256
    radar_cart_res_m: float = 0.5
    camera_height: int = 256  # = ModelConfig default (CPU scale)
    camera_width: int = 320
    imu_samples: int = 48
    window: int = 4
    stride: int = 1
    imu_file: ImuFile = ImuFile.IMU_RAW
    imu_gravity: ImuGravity = ImuGravity.REMOVED  # only for imu_file=imu; imu_raw has gravity
    pose_frame: PoseFrame = PoseFrame.RADAR
    max_gap_radar_s: float = 0.375  # 1.5 x the 0.25 s radar period: one lost scan is a gap
    max_gap_camera_s: float = 0.25  # 2.5 x the 0.1 s camera period: one lost image is not
    max_gap_imu_s: float = 0.05  # 10 x the 5 ms IMU period
    max_camera_offset_s: float = 0.1  # image farther than this from a radar stamp -> invalid
    radar_range_res_m: float | None = None  # overrides metadata.yaml and the Boreas date rule

    def __post_init__(self) -> None:
        for name in ("radar_cart_px", "camera_height", "camera_width", "imu_samples", "window",
                     "stride"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"data.{name} must be a positive integer, got {value!r}")
        if self.imu_samples < 2:
            raise ValueError(f"data.imu_samples must be >= 2, got {self.imu_samples}")
        for name in ("radar_cart_res_m", "max_gap_radar_s", "max_gap_camera_s", "max_gap_imu_s",
                     "max_camera_offset_s"):
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"data.{name} must be > 0, got {value!r}")
        if self.radar_range_res_m is not None and not self.radar_range_res_m > 0:
            raise ValueError(f"data.radar_range_res_m must be > 0 m, got {self.radar_range_res_m!r}")
        # Accept plain strings when constructed directly (the YAML loader converts already).
        for name, enum_cls in (("imu_file", ImuFile), ("imu_gravity", ImuGravity),
                               ("pose_frame", PoseFrame)):
            value = getattr(self, name)
            if not isinstance(value, enum_cls):
                try:
                    object.__setattr__(self, name, enum_cls(value))
                except ValueError as err:
                    choices = [m.value for m in enum_cls]
                    raise ValueError(f"data.{name}: {value!r} is not one of {choices}") from err
