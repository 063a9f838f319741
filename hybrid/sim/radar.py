"""Navtech-like spinning radar simulator: one polar :class:`~hybrid.data.radar.RadarScan` per call.

Model (per scan of ``A`` azimuths, vectorised over azimuths and scene primitives):

1. **Motion distortion.** Azimuth ``i`` is stamped ``t_i = t_first + i / (hz A)`` and cast from
   the radar pose at its own stamp, ``T_enu_radar(t_i) = pose_fn(t_i) @ T_applanix_radar``.
2. **2-D ray casting** in the radar's horizontal plane against the scene footprints: facade and
   car-box edges (segments), poles and trunks (opaque circles), canopies (circles with partial
   transmission). Small targets are seen through the beam pattern: a circle at perpendicular
   distance ``p`` from the beam axis returns ``exp(-(p - R)^2 / (2 sigma_b^2))`` with
   ``sigma_b = r * beam_width / 2.355``.
3. **Occlusion.** Hits are sorted by range; each later hit is scaled by the two-way transmission
   of the earlier ones (0 for opaque targets).
4. **Power** of a hit ``P = 10^(rho/10) g(inc) tau^2 r^-n 10^(-2 a r / 10)`` with reflectivity
   ``rho`` [dB], incidence gain ``g = 0.1 + 0.9 cos^4(inc)`` for surfaces, range exponent ``n``
   and the weather's one-way attenuation ``a`` [dB/m]; spread over a few bins along range.
5. **Multipath ghosts**: the double bounce of near-perpendicular facades (at twice the range)
   and mirror images of poles and trunks behind facades, at ``ghost_gain_db``.
6. **Clutter and noise**: road clutter ``~ (5 m / r)^3``, precipitation volume clutter
   ``~ exp(-r / r_c)`` (weather), multiplicative speckle (gamma, ``speckle_looks``) and an
   exponential receiver noise floor; then ``10 log10`` compression to uint8 as the Navtech does.

Range of bin ``b`` is ``b * range_res_m + RADAR_RANGE_OFFSET_M`` (the reader's convention,
:mod:`hybrid.data.radar`); the first ``round(2.5 m / res)`` bins are zeroed.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from hybrid.constants import RADAR_MIN_RANGE_M, RADAR_RANGE_OFFSET_M
from hybrid.data.radar import RadarScan
from hybrid.errors import SimulationError
from hybrid.sim.sensor_config import RadarSimConfig
from hybrid.sim.weather import WeatherParams
from hybrid.sim.world import World
from hybrid.sim.world_layout import box_corners_xy

PoseFn = Callable[[np.ndarray], np.ndarray]

# Reflectivities [dB relative to 1 m^2 at 1 m] of the target classes (facade values live in World).
_CAR_DB = 24.0
_POLE_DB = 20.0
_TRUNK_DB = 15.0
_CANOPY_DB = 9.0
_CANOPY_TRANSMISSION = 0.55  # one-way amplitude-power transmission of foliage
_MAX_HITS = 8  # hits kept per azimuth after sorting
_GHOST_MAX_M = 30.0  # facades and posts considered for mirror ghosts
_FWHM_TO_SIGMA = 1.0 / 2.355


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _ray_segments(o: np.ndarray, d: np.ndarray, p0: np.ndarray, e: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Ranges (A, S) [m] (inf = miss) and incidence cosines of rays ``o + r d`` on segments.

    Args:
        o, d: (A, 2) ray origins and unit directions; p0, e: (S, 2) or (A, S, 2) segment start
            points and edge vectors (``p1 - p0``).
    """
    o3, d3 = o[:, None, :], d[:, None, :]
    denom = _cross(d3, e)
    w = p0 - o3
    with np.errstate(divide="ignore", invalid="ignore"):
        r = _cross(w, e) / denom
        u = _cross(w, d3) / denom
    ok = (np.abs(denom) > 1e-9) & (r > 0) & (u >= 0) & (u <= 1)
    r = np.where(ok, r, np.inf)
    cos_inc = np.abs(denom) / np.maximum(np.linalg.norm(e, axis=-1), 1e-9)
    return r, cos_inc


def _ray_circles(o: np.ndarray, d: np.ndarray, c: np.ndarray, radius: np.ndarray,
                 sigma_per_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Ranges (A, S) [m] (inf = miss) and beam-pattern gains of rays on circles ``c (S, 2)``."""
    w = c[None, :, :] - o[:, None, :]
    b = np.einsum("asi,ai->as", w, d)  # distance along the beam axis
    p = np.abs(_cross(d[:, None, :], w))  # perpendicular distance of the centre
    sigma = np.maximum(b, 0.5) * sigma_per_m
    miss = np.maximum(p - radius[None, :], 0.0)
    hit = (b > 0) & (miss < 2.5 * sigma)
    r = b - np.sqrt(np.maximum(radius[None, :] ** 2 - np.minimum(p, radius[None, :]) ** 2, 0.0))
    gain = np.exp(-0.5 * (miss / sigma) ** 2)
    return np.where(hit, r, np.inf), gain


def _box_edges(xy: np.ndarray, yaw: np.ndarray, lwh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edges of box footprints (..., ) -> start points and edge vectors (..., 4, 2)."""
    corners = box_corners_xy(xy, yaw, lwh[..., 0], lwh[..., 1])
    nxt = np.roll(corners, -1, axis=-2)
    return corners, nxt - corners


class RadarSimulator:
    """Simulates polar scans of a radar mounted at ``T_applanix_radar`` (4, 4) in ``world``."""

    def __init__(self, world: World, cfg: RadarSimConfig, weather: WeatherParams,
                 T_applanix_radar: np.ndarray) -> None:
        T = np.asarray(T_applanix_radar, dtype=float)
        if T.shape != (4, 4) or not np.allclose(T[3], [0, 0, 0, 1]):
            raise SimulationError(f"RadarSimulator: T_applanix_radar must be a 4x4 rigid "
                                  f"transform, got shape {T.shape}")
        self.world, self.cfg, self.weather = world, cfg, weather
        self.T_applanix_radar = T
        i = np.arange(cfg.azimuths)
        self._dt_us = 1e6 / (cfg.hz * cfg.azimuths)
        self._enc_step = cfg.encoder_size // cfg.azimuths
        self._nominal_enc = i * self._enc_step
        ranges = np.arange(cfg.range_bins) * cfg.range_res_m + RADAR_RANGE_OFFSET_M
        self._ranges_m = np.maximum(ranges, 0.1)
        self._min_bin = int(round(RADAR_MIN_RANGE_M / cfg.range_res_m))
        self._sigma_per_m = np.deg2rad(cfg.beam_width_deg) * _FWHM_TO_SIGMA
        n = np.arange(cfg.range_spread_bins, dtype=float)
        self._kernel = np.exp(-n / max(cfg.range_spread_bins / 2.5, 1e-3))
        self._kernel /= self._kernel[0]
        # static primitives, gathered once
        car_p0, car_e = _box_edges(world.car_xy, world.car_yaw, world.car_lwh)
        self._seg_p0 = np.concatenate([world.fac_p0, car_p0.reshape(-1, 2)])
        self._seg_e = np.concatenate([world.fac_p1 - world.fac_p0, car_e.reshape(-1, 2)])
        self._seg_db = np.concatenate([world.fac_refl, np.full(4 * len(world.car_xy), _CAR_DB)])
        self._seg_mid = self._seg_p0 + 0.5 * self._seg_e
        self._seg_half = 0.5 * np.linalg.norm(self._seg_e, axis=1)
        self._is_facade = np.zeros(len(self._seg_p0), bool)
        self._is_facade[: len(world.fac_p0)] = True
        self._circ_c = np.concatenate([world.pole_xy, world.tree_xy, world.tree_xy])
        self._circ_r = np.concatenate([world.pole_r, world.trunk_r, world.canopy_r])
        nt = len(world.tree_xy)
        self._circ_db = np.concatenate([np.full(len(world.pole_xy), _POLE_DB),
                                        np.full(nt, _TRUNK_DB), np.full(nt, _CANOPY_DB)])
        self._circ_tau = np.concatenate([np.zeros(len(world.pole_xy) + nt),
                                         np.full(nt, _CANOPY_TRANSMISSION)])
        self._is_post = np.concatenate([np.ones(len(world.pole_xy) + nt, bool), np.zeros(nt, bool)])

    # --- geometry per azimuth ----------------------------------------------------------------
    def _rays(self, pose_fn: PoseFn, t_us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T_enu_app = np.asarray(pose_fn(t_us), dtype=float)
        if T_enu_app.shape != (len(t_us), 4, 4):
            raise SimulationError(f"RadarSimulator.scan: pose_fn returned shape {T_enu_app.shape},"
                                  f" expected ({len(t_us)}, 4, 4) T_enu_applanix")
        T_enu_radar = T_enu_app @ self.T_applanix_radar
        return T_enu_radar[:, :2, 3], T_enu_radar

    def scan(self, pose_fn: PoseFn, t_first_azimuth_us: int, rng: np.random.Generator) -> RadarScan:
        """One revolution starting at ``t_first_azimuth_us`` [µs].

        Args:
            pose_fn: ``t_us (N,) int64 -> (N, 4, 4) T_enu_applanix`` (e.g. ``Motion.pose``).
            rng: the radar's generator (speckle, noise, clutter, encoder jitter).
        Returns:
            A RadarScan with ``(azimuths, range_bins)`` uint8 power, stamped at azimuth A/2 - 1.
        """
        cfg = self.cfg
        A = cfg.azimuths
        i = np.arange(A)
        t_az = int(t_first_azimuth_us) + np.round(i * self._dt_us).astype(np.int64)
        jitter = rng.integers(-cfg.azimuth_jitter_counts, cfg.azimuth_jitter_counts + 1, A)
        jitter[0] = max(int(jitter[0]), 0)
        encoder = np.mod(self._nominal_enc + jitter, cfg.encoder_size).astype(np.uint16)
        az = encoder.astype(float) * (2.0 * np.pi / cfg.encoder_size)
        origin, T_enu_radar = self._rays(pose_fn, t_az)
        dir_radar = np.stack([np.cos(az), np.sin(az), np.zeros(A)], axis=1)
        dirs = np.einsum("aij,aj->ai", T_enu_radar[:, :3, :3], dir_radar)[:, :2]
        dirs /= np.maximum(np.linalg.norm(dirs, axis=1, keepdims=True), 1e-9)
        centre = origin.mean(axis=0)
        reach = cfg.max_range_m + np.linalg.norm(origin[-1] - origin[0]) + 1.0
        impulses = self._impulses(self._hits(origin, dirs, centre, reach, t_az))
        self._mirror_ghosts(impulses, origin, dirs, centre)
        return RadarScan.from_azimuths(t_az, encoder, self._receive(impulses, rng), cfg.range_res_m)

    def _hits(self, origin: np.ndarray, dirs: np.ndarray, centre: np.ndarray, reach: float,
              t_az: np.ndarray) -> dict[str, np.ndarray]:
        """Every ray's hits ``(A, H)`` on the primitives within reach (facades, moving cars,
        poles and trees): range [m], gain, transmission of what is behind, the share of the
        beam it covers, whether a facade, and the incidence cosine."""
        A = len(t_az)
        seg_sel = np.linalg.norm(self._seg_mid - centre, axis=1) < reach + self._seg_half
        circ_sel = np.linalg.norm(self._circ_c - centre, axis=1) < reach + self._circ_r
        r_seg, cos_seg = _ray_segments(origin, dirs, self._seg_p0[seg_sel], self._seg_e[seg_sel])
        db_seg = np.broadcast_to(self._seg_db[seg_sel], r_seg.shape)
        mxy, myaw, _ = self.world.moving_cars(t_az)
        if mxy.shape[1]:
            near = np.linalg.norm(mxy[A // 2] - centre, axis=1) < reach + 60.0
            lwh = np.broadcast_to(self.world.mov_lwh[near], mxy[:, near].shape[:2] + (3,))
            mp0, me = _box_edges(mxy[:, near], myaw[:, near], lwh)
            r_mov, cos_mov = _ray_segments(origin, dirs, mp0.reshape(A, -1, 2),
                                           me.reshape(A, -1, 2))
            r_seg = np.concatenate([r_seg, r_mov], axis=1)
            cos_seg = np.concatenate([cos_seg, cos_mov], axis=1)
            db_seg = np.concatenate([db_seg, np.full(r_mov.shape, _CAR_DB)], axis=1)
        g_seg = 0.1 + 0.9 * cos_seg ** 4
        r_circ, g_circ = _ray_circles(origin, dirs, self._circ_c[circ_sel], self._circ_r[circ_sel],
                                      self._sigma_per_m)
        db_circ = np.broadcast_to(self._circ_db[circ_sel], r_circ.shape)
        tau_circ = np.broadcast_to(self._circ_tau[circ_sel], r_circ.shape)
        return {
            "range": np.concatenate([r_seg, r_circ], axis=1),
            "gain": np.concatenate([g_seg * 10.0 ** (db_seg / 10.0), g_circ * 10.0 ** (db_circ / 10.0)],
                                   axis=1),
            "tau": np.concatenate([np.zeros(r_seg.shape), tau_circ], axis=1),
            # circles partially in the beam (gain < 1) let the rest of the beam through
            "seen": np.concatenate([np.ones(r_seg.shape), g_circ], 1),
            "facade": np.concatenate([np.broadcast_to(self._is_facade[seg_sel], (A, seg_sel.sum())),
                                      np.zeros((A, r_seg.shape[1] - seg_sel.sum()), bool),
                                      np.zeros(r_circ.shape, bool)], axis=1),
            "cos": np.concatenate([cos_seg, np.zeros(r_circ.shape)], axis=1),
        }

    def _impulses(self, hits: dict[str, np.ndarray]) -> np.ndarray:
        """Received power per range bin ``(A, R + 2)`` before the range spread: hits sorted by
        range, each dimmed by the two-way transmission of the earlier ones, plus the double
        bounce of a near-perpendicular facade (a ghost at twice its range)."""
        cfg = self.cfg
        ranges = hits["range"]
        A = ranges.shape[0]
        k = min(_MAX_HITS, ranges.shape[1])
        impulses = np.zeros((A, cfg.range_bins + 2))
        if not k:
            return impulses
        order = np.argsort(ranges, axis=1)[:, :k]
        rk = np.take_along_axis(ranges, order, 1)
        gk = np.take_along_axis(hits["gain"], order, 1)
        tk = np.take_along_axis(hits["tau"], order, 1)
        seen = np.take_along_axis(hits["seen"], order, 1)
        pass_k = 1.0 - seen * (1.0 - tk)
        before = np.concatenate([np.ones((A, 1)), np.cumprod(pass_k, axis=1)[:, :-1]], axis=1)
        power = gk * before ** 2 * self._range_law(rk)
        power = np.where(np.isfinite(rk), power, 0.0)
        self._deposit(impulses, rk, power)
        first_fac = np.take_along_axis(hits["facade"], order[:, :1], 1)[:, 0]
        first_cos = np.take_along_axis(hits["cos"], order[:, :1], 1)[:, 0]
        ghost = first_fac & (first_cos > 0.97) & np.isfinite(rk[:, 0])
        gp = power[:, 0] * 10.0 ** (cfg.ghost_gain_db / 10.0) * 2.0 ** (-cfg.range_exponent)
        self._deposit(impulses, np.where(ghost, 2.0 * rk[:, 0], np.inf)[:, None],
                      np.where(ghost, gp, 0.0)[:, None])
        return impulses

    def _receive(self, impulses: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The receiver: impulses spread along range, speckle, ground and weather clutter,
        noise, then log power quantised to uint8 ``(A, R)`` (the blind near bins zeroed)."""
        cfg, wx = self.cfg, self.weather
        A, R = impulses.shape[0], cfg.range_bins
        signal = np.zeros((A, R))
        for j, w in enumerate(self._kernel):
            signal[:, j:] += w * impulses[:, : R - j]
        looks = cfg.speckle_looks
        signal *= rng.gamma(looks, 1.0 / looks, size=(A, R))
        r_m = self._ranges_m[None, :]
        clutter = 10.0 ** (cfg.ground_clutter_db / 10.0) * np.minimum((5.0 / r_m) ** 3, 8.0)
        if wx.radar_clutter_range_m > 0:
            clutter = clutter + 10.0 ** (wx.radar_clutter_db / 10.0) * np.exp(
                -(r_m - 5.0) / wx.radar_clutter_range_m)
        noise_db = cfg.noise_floor_db + wx.radar_noise_add_db
        total = signal + np.broadcast_to(clutter, (A, R)) * rng.exponential(1.0, (A, R)) \
            + 10.0 ** (noise_db / 10.0) * rng.exponential(1.0, (A, R))
        db = 10.0 * np.log10(np.maximum(total, 1e-30))
        low = cfg.noise_floor_db - 6.0
        power_u8 = np.clip((db - low) * (255.0 / cfg.dynamic_range_db), 0, 255).astype(np.uint8)
        power_u8[:, : self._min_bin] = 0
        return power_u8

    # --- helpers -------------------------------------------------------------------------------
    def _range_law(self, r: np.ndarray) -> np.ndarray:
        """Two-way spreading ``r^-n`` and weather attenuation for ranges ``r`` [m]."""
        r = np.where(np.isfinite(r), r, 1e9)
        atten_db = 2.0 * self.weather.radar_atten_db_per_km * 1e-3 * r
        return np.maximum(r, 1.0) ** (-self.cfg.range_exponent) * 10.0 ** (-atten_db / 10.0)

    def _deposit(self, impulses: np.ndarray, r: np.ndarray, power: np.ndarray) -> None:
        """Add ``power (A, K)`` at fractional bins of ranges ``r (A, K)`` (linear split)."""
        R = self.cfg.range_bins
        fb = (r - RADAR_RANGE_OFFSET_M) / self.cfg.range_res_m
        ok = np.isfinite(fb) & (fb >= 0) & (fb < R - 1) & (power > 0)
        if not np.any(ok):
            return
        rows = np.broadcast_to(np.arange(r.shape[0])[:, None], r.shape)[ok]
        fb, p = fb[ok], power[ok]
        b0 = np.floor(fb).astype(np.int64)
        frac = fb - b0
        np.add.at(impulses, (rows, b0), p * (1.0 - frac))
        np.add.at(impulses, (rows, b0 + 1), p * frac)

    def _mirror_ghosts(self, impulses: np.ndarray, origin: np.ndarray, dirs: np.ndarray,
                       centre: np.ndarray) -> None:
        """Mirror images of poles/trunks in nearby facades (radar -> facade -> post -> back)."""
        fac_n = len(self.world.fac_p0)
        if fac_n == 0 or not np.any(self._is_post):
            return
        p0, e = self.world.fac_p0, self.world.fac_p1 - self.world.fac_p0
        fsel = np.linalg.norm(p0 + 0.5 * e - centre, axis=1) < _GHOST_MAX_M
        posts = self._circ_c[self._is_post]
        prad = self._circ_r[self._is_post]
        psel = np.linalg.norm(posts - centre, axis=1) < _GHOST_MAX_M
        if not (np.any(fsel) and np.any(psel)):
            return
        p0, e, posts, prad = p0[fsel], e[fsel], posts[psel], prad[psel]
        length = np.maximum(np.linalg.norm(e, axis=1), 1e-9)
        n = np.stack([-e[:, 1], e[:, 0]], axis=1) / length[:, None]
        side_radar = np.sign(np.einsum("fi,fi->f", centre - p0, n))
        rel = posts[None, :, :] - p0[:, None, :]  # (F, P, 2)
        dist = np.einsum("fpi,fi->fp", rel, n)
        mirror = posts[None] - 2.0 * dist[..., None] * n[:, None, :]
        # valid: post on the radar's side, and the mirror seen through the facade piece
        to_m = mirror - centre
        denom = _cross(to_m, e[:, None, :])
        with np.errstate(divide="ignore", invalid="ignore"):
            u = _cross(p0[:, None, :] - centre, to_m) / denom
            lam = _cross(p0[:, None, :] - centre, e[:, None, :]) / denom
        ok = (np.sign(dist) == side_radar[:, None]) & (u >= 0) & (u <= 1) & (lam > 0) & (lam < 1)
        if not np.any(ok):
            return
        mirror, mrad = mirror[ok], np.broadcast_to(prad[None], ok.shape)[ok]
        r, g = _ray_circles(origin, dirs, mirror, mrad, self._sigma_per_m)
        power = g * 10.0 ** ((_POLE_DB + self.cfg.ghost_gain_db) / 10.0) * self._range_law(r)
        self._deposit(impulses, r, np.where(np.isfinite(r), power, 0.0))
