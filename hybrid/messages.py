"""The sensor messages the engine consumes (:mod:`hybrid.engine.stream`), one record per sensor.

A message source is any time-ordered iterable of these (each sensor in time order; any
interleaving): a Boreas folder (:class:`hybrid.sources.boreas.BoreasSource`), a ROS bag
(:class:`hybrid.ros.bag.BagSource`), or a user's own generator (README, "Streaming API").
``kind`` names the ``Estimator.push_*`` method that takes it.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import numpy as np

from hybrid.data.radar import RadarScan


@dataclass(frozen=True)
class ImuMessage:
    t_us: int
    omega_b: np.ndarray  # body (Applanix) frame [rad/s]
    acc_b: np.ndarray  # body frame [m/s^2] (gravity included unless EstimatorOptions says not)
    kind: str = "imu"


@dataclass(frozen=True)
class RadarMessage:
    t_us: int
    scan: RadarScan | np.ndarray  # polar scan, or a (P, P) float cartesian image in [0, 1]
    kind: str = "radar"


@dataclass(frozen=True)
class CameraMessage:
    t_us: int
    rgb: np.ndarray  # (H, W, 3) uint8 RGB at any size
    kind: str = "camera"


@dataclass(frozen=True)
class GnssMessage:
    t_us: int
    pos_enu: np.ndarray  # antenna [easting, northing, altitude] [m]
    sigma_m: np.ndarray  # 1-sigma per ENU axis [m]
    kind: str = "gnss"


Message = Union[ImuMessage, RadarMessage, CameraMessage, GnssMessage]
