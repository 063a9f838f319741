"""Weather as physical parameters of each sensor's degradation (DESIGN §7).

:func:`weather_params` turns a weather name from :data:`hybrid.constants.WEATHERS` and a strength
(0 = that weather's lighting without its degradations, 1 = nominal, up to 2 = severe) into a frozen
:class:`WeatherParams`. The radar and the camera simulators read only these numbers; the scene
(:mod:`hybrid.sim.world`) never depends on the weather.

Physics behind the numbers:

* snow / rain: falling particles (flakes, motion-blurred streaks) and drops/flakes stuck on the
  lens, a bright or grey veil (contrast loss), optical blur; on the 77 GHz radar a mild two-way
  attenuation and volume clutter close to the sensor.
* night: low ambient light, the headlight cone, shot and read noise (high gain).
* glare: low sun in view: saturated bloom, veiling glare, flare ghosts.
* fog: contrast loss growing with depth (Koschmieder: ``I = J e^(-beta z) + A (1 - e^(-beta z))``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from hybrid.constants import WEATHERS
from hybrid.errors import SimulationError

MAX_STRENGTH = 2.0


@dataclass(frozen=True)
class WeatherParams:
    """Degradation parameters of one weather; every effect is off at its default value."""

    name: str = "sunny"
    strength: float = 1.0
    # --- camera: lighting ---
    light: float = 1.0  # global illumination gain
    contrast: float = 1.0  # 1 = full scene contrast; lower pulls towards the veil colour
    veil_rgb: tuple[float, float, float] = (0.75, 0.75, 0.75)  # colour of the veil [0, 1]
    sky_top_rgb: tuple[float, float, float] = (0.35, 0.55, 0.90)
    sky_bottom_rgb: tuple[float, float, float] = (0.75, 0.85, 0.95)
    shadow: float = 0.0  # strength of directional shading on vertical faces (sunny)
    headlight: float = 0.0  # headlight illuminance gain at 10 m in its cone
    headlight_cone_deg: float = 25.0
    # --- camera: sensor and optics ---
    shot_noise: float = 0.0  # sigma of photon noise at full scale [fraction of 255], ~sqrt(signal)
    read_noise: float = 0.0  # additive gaussian sigma [fraction of 255]
    blur_sigma_px: float = 0.0  # optical blur at 320 px width (scaled with the image width)
    fog_beta_per_m: float = 0.0  # extinction coefficient
    # --- camera: particles and lens ---
    particles: int = 0  # flakes / streaks per frame at 320x256 (scaled with the area)
    particle_streak_px: float = 0.0  # streak length (0 = round flakes)
    particle_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)
    lens_blobs: int = 0  # persistent drops or flakes on the lens
    lens_blob_px: tuple[float, float] = (6.0, 18.0)  # radius range at 320 px width
    glare: float = 0.0  # bloom intensity of the sun in view (saturates at ~1)
    glare_xy: tuple[float, float] = (0.62, 0.28)  # sun position in the image [fraction of W, H]
    # --- radar ---
    radar_atten_db_per_km: float = 0.0  # one-way specific attenuation (applied two-way)
    radar_clutter_db: float = -200.0  # volume backscatter of precipitation at 5 m [dB]
    radar_clutter_range_m: float = 0.0  # e-folding range of the precipitation clutter
    radar_noise_add_db: float = 0.0  # receiver noise increase (wet radome)

    @property
    def affects_radar(self) -> bool:
        """True if any radar parameter differs from clear weather."""
        return (self.radar_atten_db_per_km > 0 or self.radar_clutter_range_m > 0
                or self.radar_noise_add_db > 0)


def _lerp(clear: float, bad: float, s: float) -> float:
    return clear + (bad - clear) * s


def _nominal(name: str) -> dict:
    """Parameters at strength 1 (only the fields that differ from WeatherParams defaults)."""
    if name == "sunny":
        return dict(shadow=0.25)
    if name == "overcast":
        return dict(light=0.8, contrast=0.85, sky_top_rgb=(0.62, 0.64, 0.68),
                    sky_bottom_rgb=(0.78, 0.79, 0.80), read_noise=0.004)
    if name == "cloudy":
        return dict(light=0.9, contrast=0.92, sky_top_rgb=(0.50, 0.60, 0.75),
                    sky_bottom_rgb=(0.80, 0.82, 0.86), shadow=0.08, read_noise=0.003)
    if name == "snow":
        return dict(light=0.85, contrast=0.55, veil_rgb=(0.88, 0.89, 0.92),
                    sky_top_rgb=(0.78, 0.79, 0.82), sky_bottom_rgb=(0.88, 0.89, 0.91),
                    blur_sigma_px=1.4, fog_beta_per_m=0.012, read_noise=0.01, particles=700,
                    particle_streak_px=0.0, lens_blobs=9, lens_blob_px=(5.0, 16.0),
                    radar_atten_db_per_km=3.0, radar_clutter_db=-31.0, radar_clutter_range_m=10.0,
                    radar_noise_add_db=0.5)
    if name == "rain":
        return dict(light=0.65, contrast=0.6, veil_rgb=(0.55, 0.57, 0.6),
                    sky_top_rgb=(0.45, 0.47, 0.50), sky_bottom_rgb=(0.60, 0.61, 0.63),
                    blur_sigma_px=1.2, fog_beta_per_m=0.008, read_noise=0.012, particles=450,
                    particle_streak_px=14.0, particle_rgb=(0.85, 0.87, 0.9), lens_blobs=12,
                    lens_blob_px=(6.0, 20.0), radar_atten_db_per_km=4.0, radar_clutter_db=-32.0,
                    radar_clutter_range_m=8.0, radar_noise_add_db=0.8)
    if name == "night":
        return dict(light=0.06, contrast=1.0, sky_top_rgb=(0.01, 0.01, 0.03),
                    sky_bottom_rgb=(0.04, 0.04, 0.06), headlight=1.2, headlight_cone_deg=22.0,
                    shot_noise=0.05, read_noise=0.03, blur_sigma_px=0.6)
    if name == "glare":
        return dict(light=1.1, contrast=0.7, veil_rgb=(1.0, 0.97, 0.88), glare=1.0, shadow=0.35,
                    sky_top_rgb=(0.55, 0.65, 0.85), sky_bottom_rgb=(0.95, 0.93, 0.85),
                    read_noise=0.004)
    if name == "fog":
        return dict(light=0.85, contrast=0.9, veil_rgb=(0.80, 0.81, 0.82), fog_beta_per_m=0.045,
                    sky_top_rgb=(0.80, 0.81, 0.82), sky_bottom_rgb=(0.80, 0.81, 0.82),
                    read_noise=0.006, radar_atten_db_per_km=0.3)
    raise SimulationError(f"unknown weather {name!r}; valid: {', '.join(WEATHERS)}")


# Lighting fields describe the weather's look at any strength; the others scale with strength.
_LIGHTING = ("sky_top_rgb", "sky_bottom_rgb", "veil_rgb", "particle_rgb", "glare_xy",
             "headlight_cone_deg", "lens_blob_px", "particle_streak_px")


def weather_params(name: str, strength: float = 1.0) -> WeatherParams:
    """Degradation parameters of weather ``name`` at ``strength`` in [0, 2].

    Scalars interpolate linearly from clear-weather values (strength 0) through the nominal values
    (1) and extrapolate to 2; counts are rounded. ``light`` interpolates too, except for ``night``
    where darkness is what the name means (it stays at its nominal value).

    Raises:
        SimulationError: unknown ``name`` (the message lists the valid ones) or strength outside
            [0, 2].
    """
    if name not in WEATHERS:
        raise SimulationError(f"unknown weather {name!r}; valid: {', '.join(WEATHERS)}")
    strength = float(strength)
    if not 0.0 <= strength <= MAX_STRENGTH:
        raise SimulationError(f"weather strength for {name!r} must be in [0, {MAX_STRENGTH:g}], "
                              f"got {strength}")
    clear = WeatherParams()
    nominal = _nominal(name)
    values = {}
    for key, bad in nominal.items():
        if key in _LIGHTING or (name == "night" and key in ("light",)):
            values[key] = bad
            continue
        base = getattr(clear, key)
        if isinstance(bad, int) and not isinstance(bad, bool):
            values[key] = int(round(max(0.0, _lerp(base, bad, strength))))
        elif isinstance(bad, tuple):
            values[key] = bad
        else:
            value = _lerp(base, bad, strength)
            if key in ("light", "contrast"):
                value = max(0.02, value)
            elif key != "radar_clutter_db":
                value = max(0.0, value)
            values[key] = value
    if "radar_clutter_db" in nominal:  # clutter power is proportional to the precipitation rate
        if strength > 0:
            values["radar_clutter_db"] = nominal["radar_clutter_db"] + 10.0 * math.log10(strength)
        else:
            values["radar_clutter_db"] = clear.radar_clutter_db
            values["radar_clutter_range_m"] = 0.0
    return replace(clear, name=name, strength=strength, **values)
