"""Settings of the simulated scene, radar and camera (owned by SIM-SENSORS).

:class:`hybrid.sim.config.SimConfig` composes these three sections. All lengths are metres, angles
degrees where the name says ``_deg``, powers dB where it says ``_db``. Defaults are CPU sized
(a 68 m radar at 0.25 m bins, a 320x256 camera) but keep the Boreas sensor geometry: 400 azimuths
at 4 Hz, encoder size 5600, 10 Hz camera.
"""
from __future__ import annotations

from dataclasses import dataclass

from hybrid.constants import (CAMERA_HZ, RADAR_AZIMUTHS, RADAR_ENCODER_SIZE, RADAR_HZ,
                              RADAR_RANGE_BINS, RADAR_RANGE_RES_M)
from hybrid.errors import ConfigError


def _check_positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not value > 0:
            raise ValueError(f"{owner}.{name} must be > 0, got {value!r}")


@dataclass(frozen=True)
class WorldConfig:
    """Procedural scene along a route (see :mod:`hybrid.sim.world`).

    Lateral offsets ``d`` are measured from the driven path, positive to the right of travel.
    The driven path is the centre of the right lane of a two-lane road.
    """

    lane_width_m: float = 3.5
    ground_below_applanix_m: float = 1.7  # height of the Applanix origin above the road surface
    end_margin_m: float = 80.0  # straight extension of the route at both ends (scene beyond ends)
    building_prob: float = 0.75  # probability that a block along each side holds a building
    block_length_m: tuple[float, float] = (12.0, 40.0)
    gap_length_m: tuple[float, float] = (4.0, 18.0)
    setback_m: tuple[float, float] = (4.0, 14.0)  # facade distance beyond the road edge
    building_height_m: tuple[float, float] = (5.0, 18.0)
    building_depth_m: tuple[float, float] = (6.0, 15.0)  # length of the side walls
    facade_segment_m: float = 10.0  # facades are split into straight pieces of at most this
    pole_spacing_m: float = 30.0
    tree_per_100m: float = 6.0
    parked_car_per_100m: float = 3.0
    moving_car_per_km: float = 6.0
    moving_speed_mps: tuple[float, float] = (6.0, 14.0)
    texture_px: int = 256  # side of the ground detail tile [px]
    texture_res_m: float = 0.04  # ground detail resolution [m/px]

    def __post_init__(self) -> None:
        _check_positive("WorldConfig", lane_width_m=self.lane_width_m,
                        ground_below_applanix_m=self.ground_below_applanix_m,
                        facade_segment_m=self.facade_segment_m, pole_spacing_m=self.pole_spacing_m,
                        texture_px=self.texture_px, texture_res_m=self.texture_res_m)
        if not 0.0 <= self.building_prob <= 1.0:
            raise ValueError(f"WorldConfig.building_prob must be in [0, 1], got "
                             f"{self.building_prob}")
        for name in ("block_length_m", "gap_length_m", "setback_m", "building_height_m",
                     "building_depth_m", "moving_speed_mps"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValueError(f"WorldConfig.{name} must be (low, high) with 0 < low <= high, "
                                 f"got ({lo}, {hi})")
        for name in ("tree_per_100m", "parked_car_per_100m", "moving_car_per_km", "end_margin_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"WorldConfig.{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class RadarSimConfig:
    """Navtech-like spinning radar (see :mod:`hybrid.sim.radar`)."""

    azimuths: int = RADAR_AZIMUTHS
    encoder_size: int = RADAR_ENCODER_SIZE
    hz: float = RADAR_HZ
    range_res_m: float = 0.25
    range_bins: int = 272  # 68 m
    beam_width_deg: float = 1.8  # horizontal two-sided -3 dB width
    range_exponent: float = 2.0  # power ~ r^-n for extended targets (2 .. 4)
    noise_floor_db: float = -38.0  # receiver noise power relative to a 1 m^2 target at 1 m [dB]
    dynamic_range_db: float = 60.0  # dB span mapped onto uint8 0..255 above noise_floor - 6 dB
    speckle_looks: float = 2.0  # gamma shape of the multiplicative speckle (1 = Rayleigh)
    ground_clutter_db: float = -32.0  # road backscatter at 5 m [dB], falls off with range
    ghost_gain_db: float = -14.0  # multipath ghosts relative to the direct return
    range_spread_bins: int = 3  # tail of each return along range (pulse + beam footprint)
    azimuth_jitter_counts: int = 1  # encoder jitter of each azimuth [counts]

    def __post_init__(self) -> None:
        _check_positive("RadarSimConfig", azimuths=self.azimuths, encoder_size=self.encoder_size,
                        hz=self.hz, range_res_m=self.range_res_m, range_bins=self.range_bins,
                        beam_width_deg=self.beam_width_deg, dynamic_range_db=self.dynamic_range_db,
                        speckle_looks=self.speckle_looks)
        if self.encoder_size % self.azimuths:
            raise ValueError(f"RadarSimConfig.encoder_size ({self.encoder_size}) must be a "
                             f"multiple of azimuths ({self.azimuths})")
        if not 1.0 <= self.range_exponent <= 4.0:
            raise ValueError(f"RadarSimConfig.range_exponent must be in [1, 4], got "
                             f"{self.range_exponent}")
        if self.range_spread_bins < 1 or self.azimuth_jitter_counts < 0:
            raise ValueError("RadarSimConfig.range_spread_bins must be >= 1 and "
                             "azimuth_jitter_counts >= 0")

    @property
    def max_range_m(self) -> float:
        """Far end of the last range bin [m]."""
        return self.range_bins * self.range_res_m


# Named radar geometries of ``hybrid simulate --radar PRESET``; everything but the bins is shared.
# ``navtech``: the Boreas Navtech CIR304-H before its 2021-09-21 upgrade, 3360 bins of 0.0596 m
# (200 m), the bin size the Boreas devkit assumes for stamps before that date, so pyboreas reads
# simulated ranges right. ``cpu``: the default, 272 bins of 0.25 m (68 m), 12x fewer bins.
RADAR_PRESETS: dict[str, RadarSimConfig] = {
    "cpu": RadarSimConfig(),
    "navtech": RadarSimConfig(range_res_m=RADAR_RANGE_RES_M, range_bins=RADAR_RANGE_BINS),
}
_PRESET_FIELDS = ("azimuths", "encoder_size", "range_res_m", "range_bins")


def radar_preset_overrides(name: str) -> list[str]:
    """``--set`` overrides that select radar preset ``name`` (later ``--set`` values still win).

    Raises:
        ConfigError: unknown preset (the known ones are listed).
    """
    if name not in RADAR_PRESETS:
        raise ConfigError(f"unknown radar preset {name!r}; expected one of {sorted(RADAR_PRESETS)}")
    preset = RADAR_PRESETS[name]
    return [f"sim.radar.{f}={getattr(preset, f)}" for f in _PRESET_FIELDS]


@dataclass(frozen=True)
class CameraSimConfig:
    """Pinhole camera rendered with OpenCV (see :mod:`hybrid.sim.camera`)."""

    width: int = 320
    height: int = 256
    hz: float = CAMERA_HZ
    exposure_s: float = 0.01  # stamp = middle of the exposure
    max_depth_m: float = 120.0  # objects and ground beyond this are not drawn (sky/haze)
    near_m: float = 0.3  # near clipping plane [m]

    def __post_init__(self) -> None:
        _check_positive("CameraSimConfig", width=self.width, height=self.height, hz=self.hz,
                        exposure_s=self.exposure_s, max_depth_m=self.max_depth_m,
                        near_m=self.near_m)
