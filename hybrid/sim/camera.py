"""Pinhole camera simulator: renders the :class:`~hybrid.sim.world.World` with OpenCV, then weather.

Rendering of one frame (camera frame: x right, y down, z forward; ``K`` already scaled):

1. **Sky**: vertical gradient by the elevation of each pixel's ray in ENU.
2. **Ground**: the road plane through the car's footprint (normal = Applanix z). Each pixel's ray
   is intersected with it (``1/z = n.K^-1 p / d``); the ground colour is a base layer (grass, with
   road, sidewalk and lane-marking quads filled as polygons) times a world-fixed, tileable detail
   texture looked up with ``cv2.remap`` (``BORDER_WRAP``) at the hit point. Far pixels use a
   low-passed copy of the texture (no aliasing shimmer).
3. **Facades**: textured quads, clipped at the near plane and drawn far-to-near with
   ``cv2.warpPerspective(..., BORDER_TRANSPARENT)`` (painter's algorithm).
4. **Objects** (trees, poles, parked and moving cars): shaded convex polygons, far-to-near.
5. A depth map (metres along the optical axis, ``inf`` for the sky) is filled with the same
   polygons from their plane equations; :meth:`CameraSimulator.render_depth` returns it.
6. **Weather** (:class:`~hybrid.sim.weather.WeatherParams`): illumination and headlight cone,
   depth-dependent fog, contrast veil, sun glare, falling particles, persistent lens blobs, optical
   blur, shot and read noise, quantisation.

Frames are stamped at mid-exposure by the writer; this module renders the instant it is given.
"""
from __future__ import annotations

import cv2
import numpy as np

from hybrid.errors import SimulationError
from hybrid.geometry import inverse
from hybrid.sim.sensor_config import CameraSimConfig
from hybrid.sim.weather import WeatherParams
from hybrid.sim.world import (
    GROUND_ASPHALT,
    GROUND_MARKING,
    GROUND_SIDEWALK,
    World,
    FACADE_TEX_M,
    box_corners_xy,
)
from hybrid.sim.config import sensor_rng

_SHIFT = 4  # sub-pixel bits of the OpenCV polygon fills
_SCALE = float(1 << _SHIFT)
_GRASS_RGB = np.array([0.30, 0.38, 0.20], np.float32)
_GROUND_RGB = {GROUND_ASPHALT: (0.30, 0.30, 0.31), GROUND_SIDEWALK: (0.55, 0.54, 0.52),
               GROUND_MARKING: (0.88, 0.88, 0.85)}
_POLE_RGB = (0.45, 0.46, 0.48)
_TRUNK_RGB = (0.30, 0.22, 0.15)
_SUN_DIR_ENU = np.array([0.5, -0.6, 0.62])  # towards the sun, for shading (sunny, glare)
_FAR_TEXTURE_PX = 2.0  # use the low-passed ground texture where a pixel covers > 2 texels
_CIRCLE_SIDES = 14


def _clip_near(poly_c: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a convex 3-D polygon (K, 3) in camera coordinates to z >= near."""
    out = []
    k = len(poly_c)
    for i in range(k):
        a, b = poly_c[i], poly_c[(i + 1) % k]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 3)


class CameraSimulator:
    """Renders RGB images and depth maps of ``world`` for a camera at ``T_applanix_camera``."""

    def __init__(self, world: World, cfg: CameraSimConfig, weather: WeatherParams, K: np.ndarray,
                 T_applanix_camera: np.ndarray) -> None:
        K = np.asarray(K, dtype=float)
        if K.shape != (3, 3) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise SimulationError(f"CameraSimulator: K must be a (3, 3) intrinsic matrix with "
                                  f"positive focal lengths [px], got shape {K.shape}")
        T = np.asarray(T_applanix_camera, dtype=float)
        if T.shape != (4, 4):
            raise SimulationError(f"CameraSimulator: T_applanix_camera must be (4, 4), got "
                                  f"{T.shape}")
        self.world, self.cfg, self.weather, self.K = world, cfg, weather, K
        self.T_applanix_camera = T
        self.T_camera_applanix = inverse(T)
        W, H = cfg.width, cfg.height
        u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
        self._rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T  # (H, W, 3), z = 1
        self._rays32 = self._rays.astype(np.float32)
        self._inv_ray_norm = (1.0 / np.linalg.norm(self._rays, axis=-1)).astype(np.float32)
        # ground detail texture: sharp and low-passed copies (tileable)
        tile = world.ground_tile
        self._tile = tile
        self._tile_far = cv2.GaussianBlur(np.tile(tile, (3, 3)), (0, 0), 1.6)[
            tile.shape[0]:2 * tile.shape[0], tile.shape[1]:2 * tile.shape[1]].copy()
        tex = world.facade_textures
        self._facade_tex = np.concatenate([tex, tex], axis=2)  # two tiles wide: 40 m of wall
        self._tex_px_per_m = tex.shape[1] / FACADE_TEX_M[0]
        self._lens = self._lens_mask()
        self._headlight_cone = self._headlight()
        self._glare_img = self._glare_image()
        self._noise_field: np.ndarray | None = None
        self._scale = W / 320.0

    # --- public API --------------------------------------------------------------------------
    def render(self, T_enu_camera: np.ndarray, t_us: int, rng: np.random.Generator) -> np.ndarray:
        """(H, W, 3) uint8 RGB image at camera pose ``T_enu_camera`` (4, 4) and stamp ``t_us``.

        ``rng`` draws the per-frame randomness (particles, noise); the scene and the lens blobs
        are fixed by the world's seed.
        """
        rgb, depth = self._draw(T_enu_camera, t_us)
        return self._weather(rgb, depth, T_enu_camera, rng)

    def render_depth(self, T_enu_camera: np.ndarray, t_us: int) -> np.ndarray:
        """(H, W) float32 depth along the optical axis [m]; ``inf`` where the ray sees the sky."""
        return self._draw(T_enu_camera, t_us)[1]

    # --- geometry ----------------------------------------------------------------------------
    def _draw(self, T_enu_camera: np.ndarray, t_us: int) -> tuple[np.ndarray, np.ndarray]:
        T_enu_camera = np.asarray(T_enu_camera, dtype=float)
        if T_enu_camera.shape != (4, 4):
            raise SimulationError(f"CameraSimulator: T_enu_camera must be (4, 4), got "
                                  f"{T_enu_camera.shape}")
        cfg, w = self.cfg, self.world
        H, W = cfg.height, cfg.width
        R_ec = T_enu_camera[:3, :3]
        R_ce = R_ec.T
        cam_w = T_enu_camera[:3, 3]
        T_enu_app = T_enu_camera @ self.T_camera_applanix
        up_w = T_enu_app[:3, 2]
        foot_w = T_enu_app[:3, 3] - w.cfg.ground_below_applanix_m * up_w
        self._frame = (R_ce, cam_w, up_w, foot_w)

        depth = np.full((H, W), np.inf, np.float32)
        shade = np.ones((H, W), np.float32)
        wx = self.weather
        rays = self._rays32
        n_c = R_ce @ up_w
        d_c = float(n_c @ (R_ce @ (foot_w - cam_w)))  # ground plane n_c . X = d_c (d_c < 0)
        inv_z = rays @ (n_c / d_c).astype(np.float32)  # 1/z of each pixel's ray on the ground
        ground = inv_z > 1.0 / cfg.max_depth_m
        any_ground, all_ground = ground.any(axis=1), ground.all(axis=1)
        r0 = int(np.argmax(any_ground)) if any_ground.any() else H  # first row with ground
        sky_end = H - int(np.argmax(~all_ground[::-1])) if not all_ground.all() else 0
        canvas = np.empty((H, W, 3), np.uint8)
        sky_lo = np.array(wx.sky_bottom_rgb, np.float32)
        # 1. sky: gradient by the elevation of each ray
        if sky_end > 0:
            elev = (rays[:sky_end] @ R_ec[2].astype(np.float32)) * self._inv_ray_norm[:sky_end]
            a = np.clip(elev * 2.0, 0.0, 1.0)[..., None]
            sky = sky_lo + a * (np.array(wx.sky_top_rgb, np.float32) - sky_lo)
            canvas[:sky_end] = (sky * 255.0 + 0.5).astype(np.uint8)
        # 2. ground, on the rows that have some
        if r0 < H:
            band = ground[r0:]
            z = 1.0 / np.maximum(inv_z[r0:], np.float32(1.0 / cfg.max_depth_m))
            depth[r0:] = np.where(band, z, np.inf)
            base = np.empty((H, W, 3), np.float32)
            base[:] = _GRASS_RGB
            self._ground_quads(base, n_c, d_c)
            # hit point relative to the world origin, in texels (float64 for the large offset)
            S = w.ground_tile.shape[0]
            off = np.mod((cam_w[:2] - w.origin_xy) / w.cfg.texture_res_m, S).astype(np.float32)
            hit = (rays[r0:] @ (R_ec[:2].T / w.cfg.texture_res_m).astype(np.float32)) * z[..., None]
            tex_px = np.mod(hit + off, np.float32(S))
            gain_near = cv2.remap(self._tile, tex_px[..., 0], tex_px[..., 1], cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_WRAP)
            gain_far = cv2.remap(self._tile_far, tex_px[..., 0], tex_px[..., 1], cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_WRAP)
            footprint = z * np.float32(1.0 / (self.K[0, 0] * w.cfg.texture_res_m))  # texels/px
            blend = np.clip((footprint - 1.0) * np.float32(1.0 / (_FAR_TEXTURE_PX - 1.0)), 0.0, 1.0)
            gain = gain_near + blend * (gain_far - gain_near)
            far = np.clip((z - 0.7 * cfg.max_depth_m) * np.float32(1.0 / (0.3 * cfg.max_depth_m)),
                          0, 1)[..., None]
            ground_rgb = base[r0:] * gain[..., None]
            ground_rgb += far * (sky_lo - ground_rgb)
            g8 = np.clip(ground_rgb * 255.0 + 0.5, 0, 255).astype(np.uint8)
            canvas[r0:] = np.where(band[..., None], g8, canvas[r0:]) if r0 < sky_end else g8
        # 3. facades, far to near
        self._facades(canvas, depth, shade)
        # 4. objects, far to near
        self._objects(canvas, depth, shade, int(t_us))
        out = canvas.astype(np.float32) * (1.0 / 255.0) * shade[..., None]
        return out, depth

    def _to_cam(self, pts_w: np.ndarray) -> np.ndarray:
        R_ce, cam_w, _, _ = self._frame
        return (pts_w - cam_w) @ R_ce.T

    def _project(self, pts_c: np.ndarray) -> np.ndarray:
        uvw = pts_c @ self.K.T
        return uvw[:, :2] / uvw[:, 2:3]

    def _plane_z(self, xy: np.ndarray) -> np.ndarray:
        """Altitude of the local ground plane at ``xy (..., 2)``."""
        _, _, up, foot = self._frame
        return foot[2] - (up[0] * (xy[..., 0] - foot[0]) + up[1] * (xy[..., 1] - foot[1])) / up[2]

    def _fill(self, canvas: np.ndarray | None, depth: np.ndarray, shade: np.ndarray,
              poly_c: np.ndarray, rgb: tuple | np.ndarray | None, shade_value: float) -> bool:
        """Clip, project and fill one planar convex polygon; update depth and shade maps."""
        poly = _clip_near(poly_c, self.cfg.near_m)
        if len(poly) < 3:
            return False
        px = self._project(poly)
        H, W = depth.shape
        if (px[:, 0].max() < 0 or px[:, 0].min() > W or px[:, 1].max() < 0 or px[:, 1].min() > H
                or np.abs(px).max() > 1e5):
            return False
        pts = np.round(px * _SCALE).astype(np.int32)
        x0, y0 = max(int(np.floor(px[:, 0].min())), 0), max(int(np.floor(px[:, 1].min())), 0)
        x1, y1 = min(int(np.ceil(px[:, 0].max())) + 1, W), min(int(np.ceil(px[:, 1].max())) + 1, H)
        if x1 <= x0 or y1 <= y0:
            return False
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, pts - np.array([x0, y0], np.int32) * int(_SCALE), 1,
                           lineType=cv2.LINE_8, shift=_SHIFT)
        m = mask.astype(bool)
        if not m.any():
            return False
        # plane through the polygon: n . X = dd in camera coordinates; z = dd / (n . ray)
        a, b = poly[1] - poly[0], poly[-1] - poly[0]
        nrm = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                        a[0] * b[1] - a[1] * b[0]])
        dd = float(nrm @ poly[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            z = dd / (self._rays32[y0:y1, x0:x1] @ nrm.astype(np.float32))
        z = np.where(np.isfinite(z) & (z > 0), z, np.float32(np.mean(poly[:, 2])))
        np.copyto(depth[y0:y1, x0:x1], z, where=m)
        shade[y0:y1, x0:x1][m] = shade_value
        if canvas is not None and rgb is not None:
            col = tuple(float(c) for c in (np.asarray(rgb, float) * 255.0))
            cv2.fillConvexPoly(canvas, pts, col, lineType=cv2.LINE_8, shift=_SHIFT)
        return True

    def _ground_quads(self, base: np.ndarray, n_c: np.ndarray, d_c: float) -> None:
        w = self.world
        _, cam_w, _, _ = self._frame
        centre = w.ground_quads.mean(axis=1)
        near = np.linalg.norm(centre - cam_w[:2], axis=1) < self.cfg.max_depth_m
        if not np.any(near):
            return
        quads = w.ground_quads[near]
        kinds = w.ground_kind[near]
        pts_w = np.concatenate([quads, self._plane_z(quads)[..., None]], axis=-1)
        pts_c = self._to_cam(pts_w.reshape(-1, 3)).reshape(-1, 4, 3)
        zmin, zmax = pts_c[..., 2].min(axis=1), pts_c[..., 2].max(axis=1)
        front = zmax > self.cfg.near_m
        whole = zmin >= self.cfg.near_m
        H, W = base.shape[:2]
        for kind in (GROUND_ASPHALT, GROUND_SIDEWALK, GROUND_MARKING):  # markings on top
            sel = front & (kinds == kind)
            polys = []
            full = sel & whole
            if np.any(full):
                uvw = pts_c[full] @ self.K.T
                px = uvw[..., :2] / uvw[..., 2:3]
                vis = ((px[..., 0].max(1) >= 0) & (px[..., 0].min(1) <= W)
                       & (px[..., 1].max(1) >= 0) & (px[..., 1].min(1) <= H)
                       & (np.abs(px).max(axis=(1, 2)) < 1e5))
                polys.extend(np.round(px[vis] * _SCALE).astype(np.int32))
            for poly_c in pts_c[sel & ~whole]:
                poly = _clip_near(poly_c, self.cfg.near_m)
                if len(poly) >= 3:
                    px = self._project(poly)
                    if np.abs(px).max() < 1e5:
                        polys.append(np.round(px * _SCALE).astype(np.int32))
            colour = _GROUND_RGB[int(kind)]
            for poly in polys:  # one by one: fillPoly would leave overlaps empty (even-odd)
                cv2.fillConvexPoly(base, poly, colour, lineType=cv2.LINE_8, shift=_SHIFT)

    def _facades(self, canvas: np.ndarray, depth: np.ndarray, shade: np.ndarray) -> None:
        w, cfg = self.world, self.cfg
        if len(w.fac_p0) == 0:
            return
        R_ce, cam_w, _, _ = self._frame
        mid = 0.5 * (w.fac_p0 + w.fac_p1)
        dist = np.linalg.norm(mid - cam_w[:2], axis=1)
        half = 0.5 * np.linalg.norm(w.fac_p1 - w.fac_p0, axis=1)
        cand = np.nonzero(dist - half < cfg.max_depth_m)[0]
        H, W = depth.shape
        sun = _SUN_DIR_ENU / np.linalg.norm(_SUN_DIR_ENU)
        for f in cand[np.argsort(-dist[cand])]:
            p0, p1 = w.fac_p0[f], w.fac_p1[f]
            z0, hgt = w.fac_z0[f], w.fac_height[f]
            length = float(np.linalg.norm(p1 - p0))
            if length < 1e-3:
                continue
            corners_w = np.array([[p0[0], p0[1], z0], [p1[0], p1[1], z0],
                                  [p1[0], p1[1], z0 + hgt], [p0[0], p0[1], z0 + hgt]])
            c = self._to_cam(corners_w)
            # keep the part of the wall in front of the near plane (along its length u in [0, 1])
            u_lo, u_hi = 0.0, 1.0
            for bot, top in ((0, 1), (3, 2)):
                za, zb = c[bot, 2], c[top, 2]
                lim = cfg.near_m + 0.05
                if za < lim and zb < lim:
                    u_lo, u_hi = 1.0, 0.0
                    break
                if za < lim:
                    u_lo = max(u_lo, (lim - za) / (zb - za))
                elif zb < lim:
                    u_hi = min(u_hi, (lim - za) / (zb - za))
            if u_hi - u_lo < 1e-3:
                continue
            q_w = np.array([corners_w[0] + u_lo * (corners_w[1] - corners_w[0]),
                            corners_w[0] + u_hi * (corners_w[1] - corners_w[0]),
                            corners_w[3] + u_hi * (corners_w[2] - corners_w[3]),
                            corners_w[3] + u_lo * (corners_w[2] - corners_w[3])])
            q_c = self._to_cam(q_w)
            px = self._project(q_c)
            if (px[:, 0].max() < 0 or px[:, 0].min() > W or px[:, 1].max() < 0
                    or px[:, 1].min() > H or np.abs(px).max() > 1e5):
                continue
            # face normal (horizontal) for shading; the wall is two-sided
            e = (p1 - p0) / length
            nrm = np.array([e[1], -e[0], 0.0])
            if nrm[:2] @ (cam_w[:2] - p0) < 0:
                nrm = -nrm
            s_val = 1.0 + self.weather.shadow * (float(nrm @ sun) - 0.3)
            if not self._fill(None, depth, shade, q_c, None, s_val):
                continue
            tex = self._facade_tex[w.fac_tex[f]]
            th, tw = tex.shape[:2]
            ppm = self._tex_px_per_m
            col0 = (w.fac_u0[f] + u_lo * length) * ppm
            col1 = (w.fac_u0[f] + u_hi * length) * ppm
            row0 = max(th - hgt * ppm, 0.0)
            c0, c1 = int(np.floor(col0)), min(int(np.ceil(col1)) + 1, tw)
            r0 = int(np.floor(row0))
            sub = tex[r0:, c0:c1]
            src = np.array([[col0 - c0, th - r0 - 0.5], [col1 - c0, th - r0 - 0.5],
                            [col1 - c0, row0 - r0], [col0 - c0, row0 - r0]], np.float32)
            # warp into the band of rows the wall covers (a contiguous view of the canvas)
            y0 = max(int(np.floor(px[:, 1].min())), 0)
            y1 = min(int(np.ceil(px[:, 1].max())) + 1, H)
            if y1 <= y0:
                continue
            M = cv2.getPerspectiveTransform(src, (px - [0.0, y0]).astype(np.float32))
            cv2.warpPerspective(sub, M, (W, y1 - y0), dst=canvas[y0:y1], flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_TRANSPARENT)

    def _objects(self, canvas: np.ndarray, depth: np.ndarray, shade: np.ndarray, t_us: int) -> None:
        w, cfg = self.world, self.cfg
        R_ce, cam_w, _, _ = self._frame
        sun = _SUN_DIR_ENU / np.linalg.norm(_SUN_DIR_ENU)
        items: list[tuple[float, list]] = []  # (distance, [(poly_c, rgb, shade)])

        def near(xy: np.ndarray, margin: float) -> np.ndarray:
            rel = xy - cam_w[:2]
            dist = np.linalg.norm(rel, axis=1)
            fwd = rel @ (R_ce[2, :2] / max(np.linalg.norm(R_ce[2, :2]), 1e-9))
            return (dist < cfg.max_depth_m) & (fwd > -margin), dist

        def billboard(xy: np.ndarray, z0: float, z1: float, radius: float) -> np.ndarray:
            view = xy - cam_w[:2]
            side = np.array([-view[1], view[0]]) / max(np.linalg.norm(view), 1e-6) * radius
            pts = np.array([[*(xy - side), z0], [*(xy + side), z0], [*(xy + side), z1],
                            [*(xy - side), z1]])
            return self._to_cam(pts)

        ok, dist = near(w.pole_xy, 1.0)
        for i in np.nonzero(ok)[0]:
            poly = billboard(w.pole_xy[i], w.pole_z0[i], w.pole_z0[i] + w.pole_h[i], w.pole_r[i])
            items.append((dist[i], [(poly, _POLE_RGB, 1.0)]))
        ok, dist = near(w.tree_xy, 4.0)
        ang = np.linspace(0.0, 2 * np.pi, _CIRCLE_SIDES, endpoint=False)
        for i in np.nonzero(ok)[0]:
            xy, z0 = w.tree_xy[i], w.tree_z0[i]
            trunk = billboard(xy, z0, z0 + w.trunk_h[i] + 0.3, w.trunk_r[i])
            cr = w.canopy_r[i]
            centre = np.array([xy[0], xy[1], z0 + w.trunk_h[i] + 0.8 * cr])
            view = centre[:2] - cam_w[:2]
            side = np.array([-view[1], view[0], 0.0]) / max(np.linalg.norm(view), 1e-6)
            up = np.array([0.0, 0.0, 0.85])  # canopies are a little flattened
            circle_w = centre + cr * (np.cos(ang)[:, None] * side + np.sin(ang)[:, None] * up)
            canopy = self._to_cam(circle_w)
            rgb = w.tree_rgb[i] / 255.0
            items.append((dist[i], [(trunk, _TRUNK_RGB, 1.0), (canopy, rgb, 1.0)]))
        cxy, cyaw, clwh, cz0, crgb = w.cars_at(t_us)
        ok, dist = near(cxy, 5.0)
        for i in np.nonzero(ok)[0]:
            faces = self._car_faces(cxy[i], cyaw[i], clwh[i], cz0[i], crgb[i] / 255.0, sun)
            items.append((dist[i], faces))
        for _, polys in sorted(items, key=lambda it: -it[0]):
            for poly_c, rgb, s_val in polys:
                self._fill(canvas, depth, shade, poly_c, rgb, s_val)

    def _car_faces(self, xy: np.ndarray, yaw: float, lwh: np.ndarray, z0: float, rgb: np.ndarray,
                   sun: np.ndarray) -> list:
        _, cam_w, _, _ = self._frame
        foot = box_corners_xy(xy[None], np.array([yaw]), lwh[None, 0], lwh[None, 1])[0]
        zb, zt = z0 + 0.25, z0 + lwh[2]
        bottom = np.concatenate([foot, np.full((4, 1), zb)], 1)
        top = np.concatenate([foot, np.full((4, 1), zt)], 1)
        faces = []
        for k in range(4):
            j = (k + 1) % 4
            quad_w = np.array([bottom[k], bottom[j], top[j], top[k]])
            e = foot[j] - foot[k]
            nrm = np.array([e[1], -e[0], 0.0]) / max(np.linalg.norm(e), 1e-9)  # outward (ccw)
            ctr = quad_w.mean(0)
            if nrm @ (cam_w - ctr) <= 0:
                continue
            s_val = 0.8 + self.weather.shadow * float(nrm @ sun)
            faces.append((float(np.linalg.norm(ctr - cam_w)), self._to_cam(quad_w), rgb, s_val))
            # windows: the upper band of each side, dark glass
            a = 0.55
            e3 = np.append(e, 0.0)
            win_w = np.array([bottom[k] + a * (top[k] - bottom[k]) + 0.12 * e3,
                              bottom[j] + a * (top[j] - bottom[j]) - 0.12 * e3,
                              top[j] - 0.06 * (top[j] - bottom[j]) - 0.12 * e3,
                              top[k] - 0.06 * (top[k] - bottom[k]) + 0.12 * e3])
            faces.append((float(np.linalg.norm(ctr - cam_w)) - 0.01,
                          self._to_cam(win_w + 0.01 * nrm), (0.08, 0.09, 0.11), s_val))
        roof = top[::-1]
        if cam_w[2] > zt:
            faces.append((float(np.linalg.norm(top.mean(0) - cam_w)), self._to_cam(roof), rgb,
                          1.1))
        faces.sort(key=lambda f: -f[0])
        return [(poly, col, s) for _, poly, col, s in faces]

    # --- weather ------------------------------------------------------------------------------
    def _headlight(self) -> np.ndarray | None:
        """Headlight gain (H, W) at 10 m: a cone about the optical axis, brighter below it."""
        wx = self.weather
        if wx.headlight <= 0:
            return None
        rays = self._rays
        cos_off = np.clip(rays[..., 2] / np.linalg.norm(rays, axis=-1), -1.0, 1.0)
        off_deg = np.degrees(np.arccos(cos_off))
        tilt = np.clip(rays[..., 1] * 3.0 + 0.6, 0.2, 1.0)  # the lamps point slightly down
        cone = wx.headlight * np.exp(-0.5 * (off_deg / wx.headlight_cone_deg) ** 2) * tilt
        return cone.astype(np.float32)

    def _lens_mask(self) -> np.ndarray | None:
        """Soft mask (H, W) of the persistent lens blobs (drops or flakes), from the world seed."""
        wx, cfg = self.weather, self.cfg
        if wx.lens_blobs <= 0:
            return None
        rng = sensor_rng(self.world.seed, f"camera/lens/{wx.name}")
        s = cfg.width / 320.0
        mask = np.zeros((cfg.height, cfg.width), np.float32)
        for _ in range(wx.lens_blobs):
            cx, cy = rng.uniform(0, cfg.width), rng.uniform(0, cfg.height)
            r = rng.uniform(*wx.lens_blob_px) * s
            ax = (r, r * rng.uniform(0.6, 1.0))
            cv2.ellipse(mask, (int(cx), int(cy)), (int(ax[0]), int(ax[1])), rng.uniform(0, 180),
                        0, 360, 1.0, -1)
        return cv2.GaussianBlur(mask, (0, 0), 2.0 * s)

    def _weather(self, rgb: np.ndarray, depth: np.ndarray, T_enu_camera: np.ndarray,
                 rng: np.random.Generator) -> np.ndarray:
        wx, cfg = self.weather, self.cfg
        H, W = depth.shape
        s = self._scale
        veil = np.array(wx.veil_rgb, np.float32)
        img = rgb * wx.light
        finite = np.isfinite(depth)
        if wx.headlight > 0:  # headlight cone on everything but the sky, ~ 1/z^2 beyond 10 m
            z = np.where(finite, depth, np.float32(1e6))
            lit = self._headlight_cone * np.minimum((10.0 / np.maximum(z, 1.0)) ** 2, 2.0)
            img = img + rgb * lit[..., None]
        # fog (Koschmieder, J e^(-beta z) + A (1 - e^(-beta z))) then the contrast veil
        # (c I + (1 - c) A), folded into one blend towards the veil A:
        # I' = A + (I - A) c e^(-beta z)
        if wx.fog_beta_per_m > 0 or wx.contrast < 1.0:
            keep = np.float32(wx.contrast)
            if wx.fog_beta_per_m > 0:
                keep = keep * np.exp(-wx.fog_beta_per_m * np.where(finite, depth, np.float32(1e4)))
                keep = keep.astype(np.float32)[..., None]
            a = veil * np.float32(wx.light)
            img = a + (img - a) * keep
        if self._glare_img is not None:
            img = img + self._glare_img
        if wx.particles > 0:
            img = self._particles(img, rng)
        if self._lens is not None:  # drops/flakes on the lens: a smeared, veiled copy
            m = self._lens[..., None]
            half = cv2.pyrDown(img)
            smeared = cv2.resize(cv2.GaussianBlur(half, (0, 0), 2.5 * s), (W, H),
                                 interpolation=cv2.INTER_LINEAR)
            blob = 0.6 * smeared + 0.4 * veil * max(wx.light, 0.3)
            img = img + (blob - img) * m
        if wx.blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), wx.blur_sigma_px * s)
        if wx.shot_noise > 0 or wx.read_noise > 0:
            sigma = np.sqrt(wx.shot_noise ** 2 * np.clip(img, 0, 1) + wx.read_noise ** 2)
            img = img + sigma * self._noise(rng)
        return np.clip(img * 255.0 + 0.5, 0, 255).astype(np.uint8)

    def _noise(self, rng: np.random.Generator) -> np.ndarray:
        """(H, W, 3) float32 unit gaussian noise: a random window of a 2x larger field drawn once
        (drawing 250k normals per frame would cost more than rendering), randomly flipped."""
        H, W = self.cfg.height, self.cfg.width
        if self._noise_field is None:
            field_rng = sensor_rng(self.world.seed, "camera/noise")
            self._noise_field = field_rng.standard_normal((2 * H, 2 * W, 3), dtype=np.float32)
        dy, dx = int(rng.integers(H)), int(rng.integers(W))
        out = self._noise_field[dy:dy + H, dx:dx + W]
        flip = int(rng.integers(4))
        if flip & 1:
            out = out[::-1]
        if flip & 2:
            out = out[:, ::-1]
        return -out if rng.random() < 0.5 else out

    def _glare_image(self) -> np.ndarray | None:
        """Additive (H, W, 3) sun bloom, veiling halo and flare ghosts (fixed in the image)."""
        wx, cfg = self.weather, self.cfg
        if wx.glare <= 0:
            return None
        H, W = cfg.height, cfg.width
        u, v = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
        cx, cy = wx.glare_xy[0] * W, wx.glare_xy[1] * H
        r2 = ((u - cx) ** 2 + (v - cy) ** 2) / (W * W)
        core = 2.5 * np.exp(-r2 / (2 * 0.05 ** 2))
        halo = 0.6 * np.exp(-r2 / (2 * 0.2 ** 2))  # veiling glare
        bloom = wx.glare * (core + halo)
        out = bloom[..., None] * np.array([1.0, 0.95, 0.8], np.float32)
        # flare ghosts mirrored through the image centre
        for k, (frac, rad, gain) in enumerate(((-0.5, 0.04, 0.35), (-1.0, 0.08, 0.25),
                                               (0.4, 0.025, 0.3))):
            gx = W / 2 + frac * (cx - W / 2)
            gy = H / 2 + frac * (cy - H / 2)
            g2 = ((u - gx) ** 2 + (v - gy) ** 2) / (W * W)
            out = out + (wx.glare * gain * np.exp(-g2 / (2 * rad ** 2)))[..., None] * \
                np.array([0.9, 1.0, 0.8 + 0.1 * k], np.float32)
        return out.astype(np.float32)

    def _particles(self, img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        wx, cfg = self.weather, self.cfg
        H, W = img.shape[:2]
        s = self._scale
        n = int(round(wx.particles * (W * H) / (320.0 * 256.0)))
        layer = np.zeros((H, W), np.float32)
        x = rng.uniform(0, W, n)
        y = rng.uniform(0, H, n)
        size = rng.gamma(2.0, 0.6, n) * s  # near flakes are big, most are small
        alpha = rng.uniform(0.4, 1.0, n)
        if wx.particle_streak_px > 0:  # rain: motion-blurred streaks, nearly vertical
            length = wx.particle_streak_px * s * rng.uniform(0.5, 1.5, n)
            ang = np.deg2rad(rng.normal(95.0, 6.0, n))
            # splat each streak as samples every ~0.7 px along it (vectorised line drawing)
            steps = max(int(np.ceil(length.max() / 0.7)), 2) if n else 2
            f = np.linspace(0.0, 1.0, steps)[None, :]
            xs = x[:, None] + f * (length * np.cos(ang))[:, None]
            ys = y[:, None] + f * (length * np.sin(ang))[:, None]
            w = np.broadcast_to((alpha * 0.6 * 0.7 * 1.8)[:, None], xs.shape)
            self._splat(layer, xs.ravel(), ys.ravel(), w.ravel())
            layer = cv2.GaussianBlur(layer, (0, 0), 0.5 * s)
        else:  # snow: round flakes; the few big near ones as discs, the rest as blurred points
            big = size > 1.6 * s
            for k in np.nonzero(big)[0]:
                cv2.circle(layer, (int(x[k] * 16), int(y[k] * 16)), int(size[k] * 16),
                           float(alpha[k]), -1, cv2.LINE_AA, 4)
            small = ~big
            # a point blurred with sigma 0.7 px peaks at 1 / (2 pi 0.49) ~ 0.32: scale to alpha
            self._splat(layer, x[small], y[small], alpha[small] * 3.1 * size[small] / s)
            layer = cv2.GaussianBlur(layer, (0, 0), 0.7 * s)
        layer = np.clip(layer, 0, 1)[..., None]
        colour = np.array(wx.particle_rgb, np.float32) * max(wx.light, 0.25)
        return img * (1 - layer) + colour * layer


    @staticmethod
    def _splat(layer: np.ndarray, x: np.ndarray, y: np.ndarray, w: np.ndarray) -> None:
        """Add weights ``w`` at sub-pixel points ``(x, y)`` of ``layer`` (bilinear)."""
        H, W = layer.shape
        x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
        fx, fy = (x - x0).astype(np.float32), (y - y0).astype(np.float32)
        idx, wts = [], []
        for dx, dy, wt in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)),
                           (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
            xi, yi = x0 + dx, y0 + dy
            ok = (xi >= 0) & (xi < W) & (yi >= 0) & (yi < H)
            idx.append(yi[ok] * W + xi[ok])
            wts.append((w * wt)[ok])
        acc = np.bincount(np.concatenate(idx), np.concatenate(wts), minlength=H * W)
        layer += acc.reshape(H, W).astype(np.float32)


# --- evaluation helpers (tests, benchmarks) ------------------------------------------------------

def motion_flow(depth: np.ndarray, K: np.ndarray, T_c0_c1: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Optical flow implied by a static scene's depth and the camera motion.

    Args:
        depth: (H, W) depth of frame 0 along the optical axis [m] (``inf`` = sky).
        K: (3, 3) intrinsics [px]. T_c0_c1: (4, 4) pose of camera 1 in camera 0.
    Returns:
        ``flow (H, W, 2)`` float32 [px] (pixel of frame 0 -> its position in frame 1) and
        ``valid (H, W)`` bool (finite depth, in front of camera 1).
    """
    depth = np.asarray(depth, np.float64)
    H, W = depth.shape
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T
    finite = np.isfinite(depth)
    X0 = rays * np.where(finite, depth, 1.0)[..., None]
    T_c1_c0 = inverse(T_c0_c1)
    X1 = X0 @ T_c1_c0[:3, :3].T + T_c1_c0[:3, 3]
    valid = finite & (X1[..., 2] > 0.3)
    p = X1 @ np.asarray(K, float).T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv1 = p[..., :2] / p[..., 2:3]
    flow = np.where(valid[..., None], uv1 - np.stack([u, v], -1), 0.0)
    return flow.astype(np.float32), valid


def tracked_flow_error(rgb0: np.ndarray, rgb1: np.ndarray, flow_true: np.ndarray,
                       valid: np.ndarray, max_corners: int = 400, border_px: int = 8) -> float:
    """Median end-point error [px] of pyramidal Lucas-Kanade tracks against the true flow.

    Shi-Tomasi corners of frame 0 (inside ``valid``, away from the border) are tracked into frame
    1; a track that LK reports lost counts as an infinite error, so losing features degrades the
    score as much as tracking them wrongly. Returns ``inf`` when no corner is found.
    """
    g0 = cv2.cvtColor(rgb0, cv2.COLOR_RGB2GRAY)
    g1 = cv2.cvtColor(rgb1, cv2.COLOR_RGB2GRAY)
    mask = valid.copy()
    mask[:border_px], mask[-border_px:], mask[:, :border_px], mask[:, -border_px:] = (False,) * 4
    pts = cv2.goodFeaturesToTrack(g0, max_corners, 0.01, 5, mask=mask.astype(np.uint8))
    if pts is None:
        return float("inf")
    p1, status, _ = cv2.calcOpticalFlowPyrLK(g0, g1, pts, None, winSize=(21, 21), maxLevel=4)
    p0 = pts[:, 0]
    ij = np.clip(np.round(p0).astype(int), 0, [g0.shape[1] - 1, g0.shape[0] - 1])
    err = np.linalg.norm((p1[:, 0] - p0) - flow_true[ij[:, 1], ij[:, 0]], axis=1)
    err = np.where(status[:, 0] == 1, err, np.inf)
    return float(np.median(err))
