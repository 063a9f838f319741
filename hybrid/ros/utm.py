"""WGS84 latitude/longitude <-> UTM easting/northing (Krüger series to order n^6, Karney 2011).

Boreas positions (``easting``/``northing`` in the pose and GNSS CSVs) are UTM zone 17 north
(Toronto); ``sensor_msgs/NavSatFix`` carries latitude/longitude, so the bag reader and writer
convert here. The series is accurate to a few nanometres within the zone; forward and inverse
agree to below 1e-6 m.
"""
from __future__ import annotations

import math

import numpy as np

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
UTM_K0 = 0.9996
UTM_FALSE_EASTING_M = 500_000.0
UTM_FALSE_NORTHING_SOUTH_M = 10_000_000.0

_N = WGS84_F / (2.0 - WGS84_F)
_E = math.sqrt(WGS84_F * (2.0 - WGS84_F))
_A = WGS84_A_M / (1.0 + _N) * (1.0 + _N**2 / 4.0 + _N**4 / 64.0 + _N**6 / 256.0)
_n = _N
_ALPHA = (
    _n / 2 - 2 * _n**2 / 3 + 5 * _n**3 / 16 + 41 * _n**4 / 180 - 127 * _n**5 / 288 + 7891 * _n**6 / 37800,
    13 * _n**2 / 48 - 3 * _n**3 / 5 + 557 * _n**4 / 1440 + 281 * _n**5 / 630 - 1983433 * _n**6 / 1935360,
    61 * _n**3 / 240 - 103 * _n**4 / 140 + 15061 * _n**5 / 26880 + 167603 * _n**6 / 181440,
    49561 * _n**4 / 161280 - 179 * _n**5 / 168 + 6601661 * _n**6 / 7257600,
    34729 * _n**5 / 80640 - 3418889 * _n**6 / 1995840,
    212378941 * _n**6 / 319334400,
)
_BETA = (
    _n / 2 - 2 * _n**2 / 3 + 37 * _n**3 / 96 - _n**4 / 360 - 81 * _n**5 / 512 + 96199 * _n**6 / 604800,
    _n**2 / 48 + _n**3 / 15 - 437 * _n**4 / 1440 + 46 * _n**5 / 105 - 1118711 * _n**6 / 3870720,
    17 * _n**3 / 480 - 37 * _n**4 / 840 - 209 * _n**5 / 4480 + 5569 * _n**6 / 90720,
    4397 * _n**4 / 161280 - 11 * _n**5 / 504 - 830251 * _n**6 / 7257600,
    4583 * _n**5 / 161280 - 108847 * _n**6 / 3991680,
    20648693 * _n**6 / 638668800,
)
_J = np.arange(1, 7)[:, None]


def central_meridian_deg(zone: int) -> float:
    """Longitude of the central meridian of UTM ``zone`` (1..60) [deg]."""
    if not 1 <= int(zone) <= 60:
        raise ValueError(f"UTM zone must be 1..60, got {zone}")
    return 6.0 * int(zone) - 183.0


def to_utm(lat_deg, lon_deg, zone: int, north: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Latitude/longitude [deg] (arrays) -> (easting, northing) [m] in ``zone``."""
    phi = np.radians(np.asarray(lat_deg, float)).reshape(-1)
    lam = np.radians(np.asarray(lon_deg, float)).reshape(-1) - math.radians(central_meridian_deg(zone))
    s = np.sin(phi)
    t = np.sinh(np.arctanh(s) - _E * np.arctanh(_E * s))
    xi_p = np.arctan2(t, np.cos(lam))
    eta_p = np.arctanh(np.sin(lam) / np.sqrt(1.0 + t * t))
    a = np.asarray(_ALPHA)[:, None]
    xi = xi_p + np.sum(a * np.sin(2 * _J * xi_p) * np.cosh(2 * _J * eta_p), axis=0)
    eta = eta_p + np.sum(a * np.cos(2 * _J * xi_p) * np.sinh(2 * _J * eta_p), axis=0)
    easting = UTM_FALSE_EASTING_M + UTM_K0 * _A * eta
    northing = UTM_K0 * _A * xi + (0.0 if north else UTM_FALSE_NORTHING_SOUTH_M)
    return easting, northing


def from_utm(easting, northing, zone: int, north: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(easting, northing) [m] in ``zone`` -> latitude/longitude [deg] (arrays)."""
    xi = (np.asarray(northing, float).reshape(-1) - (0.0 if north else UTM_FALSE_NORTHING_SOUTH_M)) \
        / (UTM_K0 * _A)
    eta = (np.asarray(easting, float).reshape(-1) - UTM_FALSE_EASTING_M) / (UTM_K0 * _A)
    b = np.asarray(_BETA)[:, None]
    xi_p = xi - np.sum(b * np.sin(2 * _J * xi) * np.cosh(2 * _J * eta), axis=0)
    eta_p = eta - np.sum(b * np.cos(2 * _J * xi) * np.sinh(2 * _J * eta), axis=0)
    tau_p = np.sin(xi_p) / np.sqrt(np.sinh(eta_p) ** 2 + np.cos(xi_p) ** 2)
    lam = np.arctan2(np.sinh(eta_p), np.cos(xi_p))
    # Conformal -> geodetic latitude: Newton on tau = tan(phi) (converges in 2-3 steps).
    tau = tau_p.copy()
    for _ in range(6):
        sigma = np.sinh(_E * np.arctanh(_E * tau / np.sqrt(1.0 + tau * tau)))
        tau_i = tau * np.sqrt(1.0 + sigma * sigma) - sigma * np.sqrt(1.0 + tau * tau)
        d = (1.0 - _E**2) * np.sqrt(1.0 + tau_i * tau_i) * np.sqrt(1.0 + tau * tau) \
            / (1.0 + (1.0 - _E**2) * tau * tau)
        tau = tau + (tau_p - tau_i) / d
    return np.degrees(np.arctan(tau)), np.degrees(lam) + central_meridian_deg(zone)
