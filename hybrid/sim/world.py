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

from hybrid.errors import SimulationError
from hybrid.sim.config import sensor_rng
from hybrid.sim.sensor_config import WorldConfig
from hybrid.sim.world_layout import WorldBuilder, resample_route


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
        route_s, route_xy, route_z, route_dir = resample_route(T, cfg)
        builder = WorldBuilder(cfg, sensor_rng(seed, "world"), route_s, route_xy, route_z, route_dir)
        return cls(**builder.build(int(seed)))
