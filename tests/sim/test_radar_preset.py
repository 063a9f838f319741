"""Named radar presets of ``hybrid simulate --radar``."""
import pytest

from hybrid.config import load_config
from hybrid.constants import RADAR_RANGE_BINS, RADAR_RANGE_RES_M
from hybrid.errors import ConfigError
from hybrid.sim.sensor_config import RADAR_PRESETS, RadarSimConfig, radar_preset_overrides


def test_navtech_preset_is_the_boreas_geometry():
    cfg = load_config(None, radar_preset_overrides("navtech")).sim.radar
    assert (cfg.azimuths, cfg.range_bins, cfg.range_res_m) == (400, 3360, 0.0596)
    assert cfg == RADAR_PRESETS["navtech"]
    assert cfg.max_range_m == pytest.approx(RADAR_RANGE_BINS * RADAR_RANGE_RES_M)


def test_cpu_preset_is_the_default_and_later_overrides_win():
    assert load_config(None, radar_preset_overrides("cpu")).sim.radar == RadarSimConfig()
    cfg = load_config(None, radar_preset_overrides("navtech") + ["sim.radar.range_bins=1000"])
    assert (cfg.sim.radar.range_bins, cfg.sim.radar.range_res_m) == (1000, 0.0596)


def test_unknown_preset_names_the_known_ones():
    with pytest.raises(ConfigError, match=r"unknown radar preset 'oxford'.*\['cpu', 'navtech'\]"):
        radar_preset_overrides("oxford")
