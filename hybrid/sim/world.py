"""A persistent, seeded 3-D scene along a route, shared by the radar and the camera simulators.

:meth:`World.generate` places, along the driven path (the centre of the right lane of a two-lane
road, extended straight by ``WorldConfig.end_margin_m`` at both ends):

* building facades (vertical rectangles, split into straight pieces, with side walls),
* poles (vertical cylinders), trees (trunk cylinder + canopy sphere), parked cars (boxes),
* moving cars on the opposite lane, whose pose is a function of time only,
* the road surface, sidewalks and lane markings as ground quads, and
* appearance: a tileable ground detail texture and a bank of facade textures.

Everything is in the ENU frame [m]; heights are above the local road surface (``route_z``, the
route's Applanix altitude minus ``ground_below_applanix_m``). Lateral offsets ``d`` are positive to
the right of travel. Nothing here depends on the weather: the same seed and route give the same
world whatever the sensors or weather (tested).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from hybrid.errors import SimulationError
from hybrid.sim.config import sensor_rng
from hybrid.sim.sensor_config import WorldConfig

# Ground quad kinds (colour chosen by the camera).
GROUND_ASPHALT, GROUND_SIDEWALK, GROUND_MARKING = 0, 1, 2
_ROUTE_STEP_M = 1.0  # resampling step of the route [m]
_PIECE_M = 3.0  # length of road / sidewalk / marking pieces [m]
_SIDEWALK_M = 2.5
_PARKING_M = 2.5  # parking strip right of the driven lane
_MARKING_W_M = 0.15
_DASH_M, _DASH_PERIOD_M = 3.0, 9.0
_FACADE_TEX_HW = (256, 256)  # texture size [px] covering FACADE_TEX_M
FACADE_TEX_M = (20.0, 20.0)  # height, width of wall covered by one facade texture [m]
_N_FACADE_TEX = 10


def box_corners_xy(center_xy: np.ndarray, yaw_rad: np.ndarray, length_m: np.ndarray,
                   width_m: np.ndarray) -> np.ndarray:
    """Footprint corners of oriented boxes: (..., 2) centres -> (..., 4, 2), counter-clockwise.

    ``yaw_rad`` is the heading of the box's length axis from ENU x (east), counter-clockwise.
    """
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    hl, hw = 0.5 * np.asarray(length_m), 0.5 * np.asarray(width_m)
    sx = np.array([1.0, -1.0, -1.0, 1.0])
    sy = np.array([1.0, 1.0, -1.0, -1.0])
    lx = sx * hl[..., None]
    ly = sy * hw[..., None]
    x = center_xy[..., 0:1] + c[..., None] * lx - s[..., None] * ly
    y = center_xy[..., 1:2] + s[..., None] * lx + c[..., None] * ly
    return np.stack([x, y], axis=-1)


def _periodic_noise(rng: np.random.Generator, size: int, sigmas_px: tuple[float, ...],
                    weights: tuple[float, ...]) -> np.ndarray:
    """Tileable multi-scale noise (size, size), zero mean, unit std (Fourier-domain filtering)."""
    f = np.fft.fftfreq(size)
    f2 = f[:, None] ** 2 + f[None, :] ** 2
    out = np.zeros((size, size))
    for sigma, w in zip(sigmas_px, weights):
        white = np.fft.fft2(rng.standard_normal((size, size)))
        layer = np.real(np.fft.ifft2(white * np.exp(-2.0 * (np.pi * sigma) ** 2 * f2)))
        out += w * layer / (layer.std() + 1e-12)
    return (out - out.mean()) / (out.std() + 1e-12)


def _facade_texture(rng: np.random.Generator) -> np.ndarray:
    """One facade texture (H, W, 3) uint8 RGB: wall colour, noise, a grid of windows."""
    h, w = _FACADE_TEX_HW
    px_per_m = h / FACADE_TEX_M[0]
    base = np.array(rng.choice([(150, 80, 60), (170, 160, 140), (120, 120, 125), (200, 190, 170),
                                (90, 100, 110), (160, 120, 90)]), float)
    base = base * rng.uniform(0.8, 1.15)
    noise = _periodic_noise(rng, max(h, w), (0.6, 2.0, 6.0), (0.5, 0.35, 0.3))[:h, :w]
    tex = base[None, None, :] * (1.0 + 0.18 * noise[..., None])
    # windows: rows every floor_m, columns every bay_m; glass darker with a bit of sky reflection
    floor_m, bay_m = rng.uniform(2.8, 3.6), rng.uniform(2.0, 3.5)
    win_h, win_w = floor_m * rng.uniform(0.4, 0.6), bay_m * rng.uniform(0.35, 0.6)
    glass = np.array(rng.choice([(40, 50, 60), (70, 90, 110), (30, 30, 35)]), float)
    yy = (np.arange(h)[::-1] / px_per_m)[:, None]  # height above ground [m] (row 0 = top)
    xx = (np.arange(w) / px_per_m)[None, :]
    in_win = ((np.mod(yy - 1.0, floor_m) < win_h) & (yy > 1.0)
              & (np.mod(xx, bay_m) < win_w))
    sky_reflection = 40.0 * (yy / 20.0)[..., None]
    glass_img = glass[None, None, :] * (1.0 + 0.25 * noise[..., None]) + sky_reflection
    tex = np.where(in_win[..., None], glass_img, tex)
    return np.clip(tex, 0, 255).astype(np.uint8)


@dataclass(frozen=True, eq=False)
class World:
    """The static scene and the moving cars. All arrays are read-only numpy arrays in ENU [m].

    Attributes (shapes): route ``route_s (M,)`` arc length, ``route_xy (M, 2)``, ``route_z (M,)``
    road altitude, ``route_dir (M, 2)`` unit direction of travel; facades ``fac_p0/fac_p1 (F, 2)``,
    ``fac_z0 (F,)``, ``fac_height (F,)``, ``fac_tex (F,)`` texture index, ``fac_u0 (F,)`` texture
    column offset [m], ``fac_refl (F,)`` radar reflectivity [dB]; poles ``pole_xy (P, 2)``,
    ``pole_r (P,)``, ``pole_z0``, ``pole_h``; trees ``tree_xy (T, 2)``, ``trunk_r``, ``trunk_h``,
    ``canopy_r``, ``tree_z0``, ``tree_rgb (T, 3)``; parked cars ``car_xy (C, 2)``, ``car_yaw (C,)``,
    ``car_lwh (C, 3)``, ``car_z0 (C,)``, ``car_rgb (C, 3)``; moving cars ``mov_s0 (K,)`` [m],
    ``mov_speed (K,)`` [m/s, towards decreasing s], ``mov_d (K,)``, ``mov_lwh (K, 3)``,
    ``mov_rgb (K, 3)``; ground ``ground_quads (Q, 4, 2)``, ``ground_kind (Q,)``; textures
    ``ground_tile (S, S) float32`` (multiplicative gain around 1, tileable, ``texture_res_m``
    per px), ``facade_textures (NT, 256, 256, 3) uint8``.
    """

    seed: int
    cfg: WorldConfig
    origin_xy: np.ndarray
    route_s: np.ndarray
    route_xy: np.ndarray
    route_z: np.ndarray
    route_dir: np.ndarray
    fac_p0: np.ndarray
    fac_p1: np.ndarray
    fac_z0: np.ndarray
    fac_height: np.ndarray
    fac_tex: np.ndarray
    fac_u0: np.ndarray
    fac_refl: np.ndarray
    pole_xy: np.ndarray
    pole_r: np.ndarray
    pole_z0: np.ndarray
    pole_h: np.ndarray
    tree_xy: np.ndarray
    trunk_r: np.ndarray
    trunk_h: np.ndarray
    canopy_r: np.ndarray
    tree_z0: np.ndarray
    tree_rgb: np.ndarray
    car_xy: np.ndarray
    car_yaw: np.ndarray
    car_lwh: np.ndarray
    car_z0: np.ndarray
    car_rgb: np.ndarray
    mov_s0: np.ndarray
    mov_speed: np.ndarray
    mov_d: np.ndarray
    mov_lwh: np.ndarray
    mov_rgb: np.ndarray
    ground_quads: np.ndarray
    ground_kind: np.ndarray
    ground_tile: np.ndarray
    facade_textures: np.ndarray

    # --- route geometry ------------------------------------------------------------------
    @property
    def route_length_m(self) -> float:
        return float(self.route_s[-1])

    def route_point(self, s_m: np.ndarray, d_m: np.ndarray | float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Point at arc length ``s_m`` (clamped) and lateral offset ``d_m`` (right +).

        Returns ``xy (..., 2)``, road altitude ``z (...,)`` and unit direction ``dir (..., 2)``.
        """
        s = np.clip(np.asarray(s_m, float), self.route_s[0], self.route_s[-1])
        x = np.interp(s, self.route_s, self.route_xy[:, 0])
        y = np.interp(s, self.route_s, self.route_xy[:, 1])
        z = np.interp(s, self.route_s, self.route_z)
        dx = np.interp(s, self.route_s, self.route_dir[:, 0])
        dy = np.interp(s, self.route_s, self.route_dir[:, 1])
        norm = np.maximum(np.hypot(dx, dy), 1e-9)
        dx, dy = dx / norm, dy / norm
        d = np.asarray(d_m, float)
        xy = np.stack([x + d * dy, y - d * dx], axis=-1)  # right of (dx, dy) is (dy, -dx)
        return xy, z, np.stack([dx, dy], axis=-1)

    # --- moving objects ------------------------------------------------------------------
    def moving_cars(self, t_us: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Footprints of the moving cars at stamps ``t_us (T,)``.

        Each drives the opposite lane against the route direction, wrapping around the route:
        ``s(t) = (s0 - v t) mod L`` (``v`` is the rate along the driven path, so on curves the
        lane's own speed differs by ``d * curvature``). Returns ``xy (T, K, 2)``,
        ``yaw_rad (T, K)`` and road ``z0 (T, K)``.
        """
        t_s = np.asarray(t_us, dtype=np.int64).astype(np.float64) * 1e-6
        length = self.route_length_m
        s = np.mod(self.mov_s0[None, :] - self.mov_speed[None, :] * np.mod(t_s, 1e5)[:, None],
                   max(length, 1.0))
        xy, z, direction = self.route_point(s, self.mov_d[None, :])
        yaw = np.arctan2(-direction[..., 1], -direction[..., 0])
        return xy, yaw, z

    def cars_at(self, t_us: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Parked and moving cars at one stamp: ``xy (C, 2)``, ``yaw (C,)``, ``lwh (C, 3)``,
        ``z0 (C,)``, ``rgb (C, 3)``."""
        mxy, myaw, mz = self.moving_cars(np.array([t_us]))
        return (np.concatenate([self.car_xy, mxy[0]]), np.concatenate([self.car_yaw, myaw[0]]),
                np.concatenate([self.car_lwh, self.mov_lwh]), np.concatenate([self.car_z0, mz[0]]),
                np.concatenate([self.car_rgb, self.mov_rgb]))

    # --- construction --------------------------------------------------------------------
    @classmethod
    def generate(cls, route_T_enu_applanix: np.ndarray, seed: int,
                 cfg: WorldConfig | None = None) -> "World":
        """Place a seeded scene along the route of Applanix poses (N, 4, 4) in ENU.

        The route is resampled every 1 m of travel (stops collapse), its direction taken from
        the travel direction (the Applanix y axis where the car stands still), and extended
        straight by ``cfg.end_margin_m`` at both ends. Objects that would end up closer to any
        part of the route than intended (curves, roundabouts, revisits) are dropped.

        Raises:
            SimulationError: poses not of shape (N, 4, 4) or not finite.
        """
        cfg = WorldConfig() if cfg is None else cfg
        T = np.asarray(route_T_enu_applanix, dtype=float)
        if T.ndim != 3 or T.shape[1:] != (4, 4) or len(T) < 1:
            raise SimulationError(f"World.generate: route must be (N, 4, 4) T_enu_applanix poses, "
                                  f"got shape {T.shape}")
        if not np.all(np.isfinite(T)):
            raise SimulationError("World.generate: route poses contain NaN or inf")
        route_s, route_xy, route_z, route_dir = _resample_route(T, cfg)
        builder = _Builder(cfg, sensor_rng(seed, "world"), route_s, route_xy, route_z, route_dir)
        return builder.build(int(seed))


def _resample_route(T: np.ndarray, cfg: WorldConfig
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    pos = T[:, :3, 3]
    step = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    keep = np.concatenate([[True], step > 1e-6])
    s, pos = s[keep], pos[keep]
    forward = T[0, :3, 1]  # Applanix y = forward
    if s[-1] < _ROUTE_STEP_M:  # (nearly) standing still: a straight along the car's forward axis
        d0 = forward[:2] / max(np.linalg.norm(forward[:2]), 1e-9)
        s = np.array([0.0, _ROUTE_STEP_M])
        pos = np.stack([pos[0], pos[0] + np.append(d0 * _ROUTE_STEP_M, 0.0)])
    n = int(np.floor(s[-1] / _ROUTE_STEP_M)) + 1
    s_new = np.linspace(0.0, (n - 1) * _ROUTE_STEP_M, n)
    if s_new[-1] < s[-1] - 1e-9:
        s_new = np.append(s_new, s[-1])
    xy = np.stack([np.interp(s_new, s, pos[:, 0]), np.interp(s_new, s, pos[:, 1])], axis=1)
    z = np.interp(s_new, s, pos[:, 2]) - cfg.ground_below_applanix_m
    # direction of travel, smoothed over ~5 m
    grad = np.gradient(xy, s_new, axis=0) if len(s_new) > 2 else np.repeat(
        (xy[-1] - xy[0])[None] / max(s_new[-1], 1e-9), len(s_new), axis=0)
    kernel = np.ones(5) / 5.0
    if len(grad) > 5:
        grad = np.stack([np.convolve(np.pad(grad[:, k], 2, mode="edge"), kernel, "valid")
                         for k in range(2)], axis=1)
    direction = grad / np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-9)
    # straight extensions at both ends
    m = int(np.ceil(cfg.end_margin_m / _ROUTE_STEP_M))
    if m > 0:
        ext = np.arange(1, m + 1) * _ROUTE_STEP_M
        head = xy[0][None] - ext[::-1, None] * direction[0][None]
        tail = xy[-1][None] + ext[:, None] * direction[-1][None]
        xy = np.concatenate([head, xy, tail])
        z = np.concatenate([np.full(m, z[0]), z, np.full(m, z[-1])])
        direction = np.concatenate([np.repeat(direction[:1], m, 0), direction,
                                    np.repeat(direction[-1:], m, 0)])
        s_new = np.concatenate([s_new[0] - ext[::-1], s_new, s_new[-1] + ext])
    s_new = s_new - s_new[0]
    return s_new, xy, z, direction


class _Builder:
    """Places the objects (one method per kind); kept out of World to keep World a record."""

    def __init__(self, cfg: WorldConfig, rng: np.random.Generator, s: np.ndarray, xy: np.ndarray,
                 z: np.ndarray, direction: np.ndarray) -> None:
        self.cfg, self.rng = cfg, rng
        self.s, self.xy, self.z, self.dir = s, xy, z, direction
        self.tree = cKDTree(xy)
        lane = cfg.lane_width_m
        self.edge_right = 0.5 * lane + _PARKING_M  # right road edge (curb) [m]
        self.edge_left = -1.5 * lane  # left road edge [m]

    def point(self, s: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.clip(s, self.s[0], self.s[-1])
        dx = np.interp(s, self.s, self.dir[:, 0])
        dy = np.interp(s, self.s, self.dir[:, 1])
        nrm = np.maximum(np.hypot(dx, dy), 1e-9)
        dx, dy = dx / nrm, dy / nrm
        x = np.interp(s, self.s, self.xy[:, 0]) + d * dy
        y = np.interp(s, self.s, self.xy[:, 1]) - d * dx
        return np.stack([x, y], axis=-1), np.interp(s, self.s, self.z), np.stack([dx, dy], -1)

    def clear_of_route(self, pts: np.ndarray, min_dist_m: np.ndarray | float) -> np.ndarray:
        """True where each point (..., 2) is at least ``min_dist_m`` from every route sample."""
        dist, _ = self.tree.query(pts.reshape(-1, 2))
        return dist.reshape(pts.shape[:-1]) >= np.broadcast_to(min_dist_m, pts.shape[:-1]) - 1e-6

    def facades(self) -> dict:
        cfg, rng = self.cfg, self.rng
        p0s, p1s, z0s, hs, texs, u0s, refls = [], [], [], [], [], [], []
        length = self.s[-1]
        for side in (1.0, -1.0):
            edge = self.edge_right if side > 0 else self.edge_left
            s = float(rng.uniform(0.0, cfg.gap_length_m[1]))
            while s < length:
                block = float(rng.uniform(*cfg.block_length_m))
                if rng.random() < cfg.building_prob:
                    d = edge + side * (_SIDEWALK_M + float(rng.uniform(*cfg.setback_m)))
                    depth = float(rng.uniform(*cfg.building_depth_m))
                    height = float(rng.uniform(*cfg.building_height_m))
                    tex = int(rng.integers(_N_FACADE_TEX))
                    refl = float(rng.uniform(26.0, 33.0))
                    n_pieces = max(1, int(np.ceil(block / cfg.facade_segment_m)))
                    ss = np.linspace(s, min(s + block, length), n_pieces + 1)
                    pts, zz, _ = self.point(ss, np.full_like(ss, d))
                    back, _, _ = self.point(ss[[0, -1]], np.full(2, d + side * depth))
                    # front pieces (drawn/cast in the order of travel) then the two side walls
                    segs = [(pts[i], pts[i + 1]) for i in range(n_pieces)]
                    segs += [(back[0], pts[0]), (pts[-1], back[1])]
                    u = 0.0
                    for a, b in segs:
                        mid = 0.5 * (a + b)
                        min_d = abs(d) - 0.5
                        if not np.all(self.clear_of_route(np.stack([a, b, mid]), min_d)):
                            continue
                        p0s.append(a)
                        p1s.append(b)
                        z0s.append(float(np.min(zz)))
                        hs.append(height)
                        texs.append(tex)
                        u0s.append(u)
                        refls.append(refl)
                        u = (u + float(np.linalg.norm(b - a))) % FACADE_TEX_M[1]
                s += block + float(rng.uniform(*cfg.gap_length_m))
        return dict(fac_p0=np.array(p0s).reshape(-1, 2), fac_p1=np.array(p1s).reshape(-1, 2),
                    fac_z0=np.array(z0s), fac_height=np.array(hs),
                    fac_tex=np.array(texs, dtype=np.int64), fac_u0=np.array(u0s),
                    fac_refl=np.array(refls))

    def _along(self, per_100m: float, side: float) -> np.ndarray:
        count = int(self.rng.poisson(per_100m * self.s[-1] / 100.0))
        return np.sort(self.rng.uniform(0.0, self.s[-1], count))

    def poles(self) -> dict:
        cfg, rng = self.cfg, self.rng
        xys, rs, z0s, hs = [], [], [], []
        for side in (1.0, -1.0):
            edge = self.edge_right if side > 0 else self.edge_left
            ss = np.arange(rng.uniform(0, cfg.pole_spacing_m), self.s[-1], cfg.pole_spacing_m)
            ss = ss + rng.uniform(-3.0, 3.0, len(ss))
            d = np.full(len(ss), edge + side * 0.7)
            xy, z, _ = self.point(ss, d)
            ok = self.clear_of_route(xy, np.abs(d) - 0.3)
            xys.append(xy[ok])
            z0s.append(z[ok])
            rs.append(rng.uniform(0.1, 0.2, len(ss))[ok])
            hs.append(rng.uniform(5.0, 9.0, len(ss))[ok])
        return dict(pole_xy=np.concatenate(xys).reshape(-1, 2), pole_r=np.concatenate(rs),
                    pole_z0=np.concatenate(z0s), pole_h=np.concatenate(hs))

    def trees(self) -> dict:
        cfg, rng = self.cfg, self.rng
        out = {k: [] for k in ("tree_xy", "trunk_r", "trunk_h", "canopy_r", "tree_z0", "tree_rgb")}
        for side in (1.0, -1.0):
            edge = self.edge_right if side > 0 else self.edge_left
            ss = self._along(cfg.tree_per_100m / 2.0, side)
            n = len(ss)
            d = edge + side * (_SIDEWALK_M * 0.6 + rng.uniform(0.0, 3.0, n))
            xy, z, _ = self.point(ss, d)
            canopy = rng.uniform(1.3, 2.8, n)
            ok = self.clear_of_route(xy, np.abs(d) - 0.3)
            out["tree_xy"].append(xy[ok])
            out["tree_z0"].append(z[ok])
            out["trunk_r"].append(rng.uniform(0.15, 0.35, n)[ok])
            out["trunk_h"].append(rng.uniform(1.8, 3.0, n)[ok])
            out["canopy_r"].append(canopy[ok])
            green = np.stack([rng.uniform(30, 70, n), rng.uniform(70, 130, n),
                              rng.uniform(20, 50, n)], axis=1)
            out["tree_rgb"].append(green[ok])
        res = {k: np.concatenate(v) for k, v in out.items()}
        res["tree_xy"] = res["tree_xy"].reshape(-1, 2)
        res["tree_rgb"] = res["tree_rgb"].reshape(-1, 3)
        return res

    def parked_cars(self) -> dict:
        cfg, rng = self.cfg, self.rng
        ss = self._along(cfg.parked_car_per_100m, 1.0)
        if len(ss) > 1:  # at least 6.5 m apart
            keep = [0]
            for i in range(1, len(ss)):
                if ss[i] - ss[keep[-1]] >= 6.5:
                    keep.append(i)
            ss = ss[keep]
        n = len(ss)
        d = np.full(n, 0.5 * cfg.lane_width_m + 0.5 * _PARKING_M + 0.1)
        xy, z, direction = self.point(ss, d)
        lwh = np.stack([rng.uniform(4.2, 4.9, n), rng.uniform(1.75, 1.95, n),
                        rng.uniform(1.4, 1.7, n)], axis=1)
        yaw = np.arctan2(direction[:, 1], direction[:, 0]) + rng.uniform(-0.05, 0.05, n)
        rgb = _car_colours(rng, n)
        corners = box_corners_xy(xy, yaw, lwh[:, 0], lwh[:, 1]) if n else np.zeros((0, 4, 2))
        ok = np.all(self.clear_of_route(corners, 0.5 * cfg.lane_width_m + 0.3), axis=1) if n \
            else np.zeros(0, bool)
        return dict(car_xy=xy[ok].reshape(-1, 2), car_yaw=yaw[ok], car_lwh=lwh[ok].reshape(-1, 3),
                    car_z0=z[ok], car_rgb=rgb[ok].reshape(-1, 3))

    def moving_cars(self) -> dict:
        cfg, rng = self.cfg, self.rng
        n = int(rng.poisson(cfg.moving_car_per_km * self.s[-1] / 1000.0))
        return dict(mov_s0=rng.uniform(0.0, self.s[-1], n),
                    mov_speed=rng.uniform(*cfg.moving_speed_mps, n),
                    mov_d=np.full(n, -cfg.lane_width_m),
                    mov_lwh=np.stack([rng.uniform(4.2, 4.9, n), rng.uniform(1.75, 1.95, n),
                                      rng.uniform(1.4, 1.7, n)], axis=1).reshape(-1, 3),
                    mov_rgb=_car_colours(rng, n))

    def ground(self) -> dict:
        lane = self.cfg.lane_width_m
        ss = np.arange(0.0, self.s[-1], _PIECE_M)
        s0, s1 = ss, np.minimum(ss + _PIECE_M + 0.05, self.s[-1])  # slight overlap: no seams
        quads, kinds = [], []

        def strip(d_lo: float, d_hi: float, a: np.ndarray, b: np.ndarray, kind: int) -> None:
            p00, _, _ = self.point(a, np.full(len(a), d_lo))
            p01, _, _ = self.point(a, np.full(len(a), d_hi))
            p11, _, _ = self.point(b, np.full(len(a), d_hi))
            p10, _, _ = self.point(b, np.full(len(a), d_lo))
            quads.append(np.stack([p00, p01, p11, p10], axis=1))
            kinds.append(np.full(len(a), kind, dtype=np.uint8))

        strip(self.edge_left - _SIDEWALK_M, self.edge_left, s0, s1, GROUND_SIDEWALK)
        strip(self.edge_right, self.edge_right + _SIDEWALK_M, s0, s1, GROUND_SIDEWALK)
        strip(self.edge_left, self.edge_right, s0, s1, GROUND_ASPHALT)
        w = 0.5 * _MARKING_W_M
        for d in (self.edge_left + 0.3, 0.5 * lane):
            strip(d - w, d + w, s0, s1, GROUND_MARKING)
        dash0 = np.arange(0.0, self.s[-1] - _DASH_M, _DASH_PERIOD_M)
        strip(-0.5 * lane - w, -0.5 * lane + w, dash0, dash0 + _DASH_M, GROUND_MARKING)
        return dict(ground_quads=np.concatenate(quads), ground_kind=np.concatenate(kinds))

    def textures(self) -> dict:
        cfg, rng = self.cfg, self.rng
        tile = _periodic_noise(rng, cfg.texture_px, (0.7, 2.0, 6.0, 18.0), (0.45, 0.4, 0.35, 0.3))
        # gain around 1 with occasional darker patches (stains, cracks)
        tile = 1.0 + 0.22 * np.tanh(tile)
        facades = np.stack([_facade_texture(rng) for _ in range(_N_FACADE_TEX)])
        return dict(ground_tile=tile.astype(np.float32), facade_textures=facades)

    def build(self, seed: int) -> World:
        # Fixed order of the draws: each kind of object always sees the same generator state.
        parts = {}
        for name, fn in (("facades", self.facades), ("poles", self.poles), ("trees", self.trees),
                         ("parked", self.parked_cars), ("moving", self.moving_cars),
                         ("ground", self.ground), ("textures", self.textures)):
            self.rng = sensor_rng(seed, f"world/{name}")
            parts.update(fn())
        for value in parts.values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
        return World(seed=seed, cfg=self.cfg, origin_xy=self.xy[0].copy(), route_s=self.s,
                     route_xy=self.xy, route_z=self.z, route_dir=self.dir, **parts)


def _car_colours(rng: np.random.Generator, n: int) -> np.ndarray:
    palette = np.array([(200, 200, 205), (30, 30, 35), (150, 20, 25), (40, 60, 120),
                        (120, 125, 130), (230, 230, 225), (60, 90, 60)], float)
    rgb = palette[rng.integers(len(palette), size=n)] * rng.uniform(0.85, 1.1, (n, 1))
    return rgb.reshape(-1, 3)
