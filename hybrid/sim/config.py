"""Simulator settings (owned by hybrid/sim/): :class:`SimConfig` and its IMU/GNSS/fault sections.

The scene, radar and camera sections live in :mod:`hybrid.sim.sensor_config`. Noise parameters are
in datasheet units (named in each field) and converted to discrete-time sigmas in one place each
(:mod:`hybrid.sim.imu`, :mod:`hybrid.sim.gnss`). Times of outages, gaps and blackouts are seconds
since the start of the simulated piece (``Motion.t0_us``).

Randomness: every stream is ``np.random.default_rng(SeedSequence([seed, crc32(name)]))``
(:func:`sensor_rng`), so a sensor's draws never depend on how many numbers another sensor drew.
"""
from __future__ import annotations

import enum
import math
import zlib
from dataclasses import dataclass, field

import numpy as np

from hybrid.sim.sensor_config import CameraSimConfig, RadarSimConfig, WorldConfig


def sensor_rng(seed: int, name: str, *extra: int) -> np.random.Generator:
    """Independent generator for stream ``name`` (e.g. ``"imu"``, ``"radar"``) of ``seed``.

    ``extra`` integers (e.g. a frame index) give further independent sub-streams.
    """
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]
                                                        + [int(e) for e in extra]))


def _intervals(owner: str, name: str, values: tuple[tuple[float, float], ...]) -> None:
    for lo, hi in values:
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
            raise ValueError(f"{owner}.{name}: interval ({lo}, {hi}) s must have 0 <= start < end")


@dataclass(frozen=True)
class ImuNoiseConfig:
    """MEMS IMU errors in datasheet units.

    Defaults are automotive-grade MEMS of the Bosch BMI088 / SMI class (datasheets: gyro noise
    density 0.014 deg/s/sqrt(Hz), accelerometer 175 ug/sqrt(Hz)); turn-on bias residuals after
    the usual static calibration and bias random walks of the order Kalibr-style MEMS
    characterisations report. All zero = a perfect IMU (:meth:`noiseless`).
    """

    gyro_noise_density_dps_rthz: float = 0.014  # white rate noise [deg/s/sqrt(Hz)]
    gyro_bias_init_dps: float = 0.05  # 1-sigma turn-on bias per axis [deg/s]
    gyro_bias_rw_dps_rts: float = 0.001  # bias random walk [deg/s per sqrt(s)]
    accel_noise_density_ug_rthz: float = 175.0  # white noise [micro-g/sqrt(Hz)]
    accel_bias_init_mg: float = 5.0  # 1-sigma turn-on bias per axis [milli-g]
    accel_bias_rw_mps2_rts: float = 0.0005  # bias random walk [m/s^2 per sqrt(s)]

    def __post_init__(self) -> None:
        for f in ("gyro_noise_density_dps_rthz", "gyro_bias_init_dps", "gyro_bias_rw_dps_rts",
                  "accel_noise_density_ug_rthz", "accel_bias_init_mg", "accel_bias_rw_mps2_rts"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"ImuNoiseConfig.{f} must be a finite number >= 0, got {v!r}")

    @classmethod
    def noiseless(cls) -> "ImuNoiseConfig":
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class GnssSimConfig:
    """Single-antenna GNSS position fixes (``applanix/gnss.csv``)."""

    enabled: bool = True
    rate_hz: float = 2.0
    sigma_horizontal_m: float = 1.0  # white noise per horizontal axis (1-sigma) [m]
    sigma_vertical_m: float = 2.0  # white noise on altitude (1-sigma) [m]
    bias_rw_m_rts: float = 0.02  # slow random-walk bias per axis [m per sqrt(s)]; 0 = none
    lever_arm_b_m: tuple[float, float, float] = (0.0, 0.4, 1.3)  # antenna in the body frame [m]
    outages: tuple[tuple[float, float], ...] = ()  # (start_s, end_s) without fixes

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise ValueError(f"GnssSimConfig.rate_hz must be > 0 Hz, got {self.rate_hz}")
        if not (self.sigma_horizontal_m > 0 and self.sigma_vertical_m > 0):
            raise ValueError("GnssSimConfig.sigma_horizontal_m and sigma_vertical_m must be > 0 m "
                             f"(gnss.csv stores them), got {self.sigma_horizontal_m}, "
                             f"{self.sigma_vertical_m}")
        if self.bias_rw_m_rts < 0:
            raise ValueError(f"GnssSimConfig.bias_rw_m_rts must be >= 0, got {self.bias_rw_m_rts}")
        _intervals("GnssSimConfig", "outages", self.outages)


class BlackoutMode(str, enum.Enum):
    """What a camera blackout writes."""

    BLACK = "black"  # the image file exists and is all zeros
    MISSING = "missing"  # no image file


@dataclass(frozen=True)
class FaultConfig:
    """Injected faults, for the reliability tests of the reader, network and graph.

    ``camera_blackouts``/``imu_gaps`` are (start_s, end_s) intervals; ``radar_drop`` scans chosen
    at random (seeded) have no file; ``timestamp_jitter_us`` is the 1-sigma error added to the
    *reported* stamp of every radar scan and camera image (file name, azimuth stamps): the
    content is sensed at the true time while the ground-truth pose files, like a dataset's
    interpolated ground truth, use the reported stamps; ``corrupt`` names sensors (``radar``,
    ``camera``) of which one file in
    the middle of the sequence is truncated to half its bytes.
    """

    camera_blackouts: tuple[tuple[float, float], ...] = ()
    camera_blackout_mode: BlackoutMode = BlackoutMode.BLACK
    radar_drop: int = 0
    imu_gaps: tuple[tuple[float, float], ...] = ()
    timestamp_jitter_us: float = 0.0
    corrupt: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _intervals("FaultConfig", "camera_blackouts", self.camera_blackouts)
        _intervals("FaultConfig", "imu_gaps", self.imu_gaps)
        if self.radar_drop < 0:
            raise ValueError(f"FaultConfig.radar_drop must be >= 0 scans, got {self.radar_drop}")
        if not (math.isfinite(self.timestamp_jitter_us) and 0 <= self.timestamp_jitter_us < 20_000):
            raise ValueError(f"FaultConfig.timestamp_jitter_us must be in [0, 20000) us, got "
                             f"{self.timestamp_jitter_us}")
        bad = sorted(set(self.corrupt) - {"radar", "camera"})
        if bad:
            raise ValueError(f"FaultConfig.corrupt: unknown sensor(s) {bad}; expected radar, camera")

    @property
    def any(self) -> bool:
        return bool(self.camera_blackouts or self.radar_drop or self.imu_gaps
                    or self.timestamp_jitter_us or self.corrupt)


@dataclass(frozen=True)
class SimConfig:
    """Everything that shapes a simulated sequence besides trajectory, weather and seed.

    ``strength`` scales the weather (0 none, 1 default, 2 extreme); ``seed`` is the default
    seed of ``hybrid simulate`` (the CLI's ``--seed`` wins).
    """

    seed: int = 0
    strength: float = 1.0
    radar: RadarSimConfig = field(default_factory=RadarSimConfig)
    camera: CameraSimConfig = field(default_factory=CameraSimConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    imu: ImuNoiseConfig = field(default_factory=ImuNoiseConfig)
    gnss: GnssSimConfig = field(default_factory=GnssSimConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)
    lidar_hz: float = 10.0  # rate of lidar_poses.csv (no lidar scans are simulated)
    workers: int = 2  # processes of one sequence (radar and camera rendered in parallel)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.strength) and 0.0 <= self.strength <= 2.0):
            raise ValueError(f"SimConfig.strength must be in [0, 2], got {self.strength}")
        if not self.lidar_hz > 0:
            raise ValueError(f"SimConfig.lidar_hz must be > 0 Hz, got {self.lidar_hz}")
        if self.workers < 1:
            raise ValueError(f"SimConfig.workers must be >= 1, got {self.workers}")
