"""Where the objects of the simulated world stand: the route resampled every metre, then facades,
poles, trees, parked and moving cars and the ground quads placed along it (the layout of
``hybrid/sim/world.py``'s docstring), each kind from its own generator."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from hybrid.sim.config import sensor_rng
from hybrid.sim.sensor_config import WorldConfig
from hybrid.sim.world_textures import FACADE_TEX_M, N_FACADE_TEX, world_textures

# Ground quad kinds (colour chosen by the camera).
GROUND_ASPHALT, GROUND_SIDEWALK, GROUND_MARKING = 0, 1, 2
_ROUTE_STEP_M = 1.0  # resampling step of the route [m]
_PIECE_M = 3.0  # length of road / sidewalk / marking pieces [m]
_SIDEWALK_M = 2.5
_PARKING_M = 2.5  # parking strip right of the driven lane
_MARKING_W_M = 0.15
_DASH_M, _DASH_PERIOD_M = 3.0, 9.0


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


def resample_route(T: np.ndarray, cfg: WorldConfig
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Arc length ``s (M,)``, ``xy (M, 2)``, road altitude ``z (M,)`` and unit direction
    ``(M, 2)`` of the route of Applanix poses ``T`` (N, 4, 4), every 1 m of travel, extended
    straight by ``cfg.end_margin_m`` at both ends (see :meth:`World.generate`)."""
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


class WorldBuilder:
    """Places the objects along the resampled route, one method per kind (World stays a record)."""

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
                    tex = int(rng.integers(N_FACADE_TEX))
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
        rgb = car_colours(rng, n)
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
                    mov_rgb=car_colours(rng, n))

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
        return world_textures(self.cfg, self.rng)

    def build(self, seed: int) -> dict:
        """Every field of :class:`~hybrid.sim.world.World`, read-only arrays."""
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
        return dict(seed=seed, cfg=self.cfg, origin_xy=self.xy[0].copy(), route_s=self.s,
                    route_xy=self.xy, route_z=self.z, route_dir=self.dir, **parts)


def car_colours(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` car colours (n, 3) [0, 255] from a palette, each a little lighter or darker."""
    palette = np.array([(200, 200, 205), (30, 30, 35), (150, 20, 25), (40, 60, 120),
                        (120, 125, 130), (230, 230, 225), (60, 90, 60)], float)
    rgb = palette[rng.integers(len(palette), size=n)] * rng.uniform(0.85, 1.1, (n, 1))
    return rgb.reshape(-1, 3)
