"""Weather parameters: every known weather, strength scaling, and the sensor asymmetry."""
from __future__ import annotations

import dataclasses

import pytest

from hybrid.constants import WEATHERS
from hybrid.errors import SimulationError
from hybrid.sim.weather import WeatherParams, weather_params


@pytest.mark.parametrize("name", WEATHERS)
def test_every_weather_has_parameters(name):
    wx = weather_params(name)
    assert isinstance(wx, WeatherParams)
    assert wx.name == name and wx.strength == 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        wx.light = 0.5  # type: ignore[misc]


def test_unknown_weather_lists_the_valid_ones():
    with pytest.raises(SimulationError, match="unknown weather 'hail'") as info:
        weather_params("hail")
    for name in WEATHERS:
        assert name in str(info.value)


@pytest.mark.parametrize("strength", [-0.1, 2.5])
def test_strength_out_of_range(strength):
    with pytest.raises(SimulationError, match=r"strength for 'snow' must be in \[0, 2\]"):
        weather_params("snow", strength)


def test_strength_scales_the_degradations():
    s0, s1, s2 = (weather_params("snow", s) for s in (0.0, 1.0, 2.0))
    assert s0.particles == 0 and s0.lens_blobs == 0 and s0.blur_sigma_px == 0.0
    assert not s0.affects_radar
    assert 0 < s1.particles < s2.particles
    assert 0 < s1.blur_sigma_px < s2.blur_sigma_px
    assert s1.contrast > s2.contrast
    assert s1.radar_clutter_db < s2.radar_clutter_db
    assert s1.radar_atten_db_per_km < s2.radar_atten_db_per_km


def test_night_is_dark_at_any_strength_and_leaves_the_radar_alone():
    for strength in (0.0, 1.0, 2.0):
        wx = weather_params("night", strength)
        assert wx.light < 0.1
        assert not wx.affects_radar
    assert weather_params("night").headlight > 0


@pytest.mark.parametrize("name", ["snow", "rain"])
def test_precipitation_hurts_radar_only_mildly(name):
    wx = weather_params(name)
    assert wx.affects_radar
    # a few dB/km: under 1 dB two-way over the 68 m of the default radar
    assert 2 * wx.radar_atten_db_per_km * 0.068 < 1.0
    assert wx.particles > 0 and wx.lens_blobs > 0 and wx.contrast < 0.8


@pytest.mark.parametrize("name", ["sunny", "overcast", "cloudy", "glare"])
def test_dry_daylight_weathers_do_not_touch_the_radar(name):
    assert not weather_params(name).affects_radar
