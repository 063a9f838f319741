"""The scene the camera simulator sees, before the weather: sky, ground, facades and objects of
the :class:`~hybrid.sim.world.World` rasterised with OpenCV, with a depth map from the same
polygons (the steps 1-5 of ``hybrid/sim/camera.py``'s docstring)."""
from __future__ import annotations

import cv2
import numpy as np

from hybrid.errors import SimulationError
from hybrid.sim.sensor_config import CameraSimConfig
from hybrid.sim.weather import WeatherParams
from hybrid.sim.world import World
from hybrid.sim.world_layout import GROUND_ASPHALT, GROUND_MARKING, GROUND_SIDEWALK, box_corners_xy
from hybrid.sim.world_textures import FACADE_TEX_M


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


class SceneRenderer:
    """Draws ``world`` for a pinhole camera ``K`` (3, 3) mounted at ``T_camera_applanix``."""

    def __init__(self, world: World, cfg: CameraSimConfig, weather: WeatherParams, K: np.ndarray,
                 T_camera_applanix: np.ndarray, rays: np.ndarray) -> None:
        self.world, self.cfg, self.weather, self.K = world, cfg, weather, K
        self.T_camera_applanix = T_camera_applanix
        self._rays32 = rays.astype(np.float32)
        self._inv_ray_norm = (1.0 / np.linalg.norm(rays, axis=-1)).astype(np.float32)
        # ground detail texture: sharp and low-passed copies (tileable)
        tile = world.ground_tile
        self._tile = tile
        self._tile_far = cv2.GaussianBlur(np.tile(tile, (3, 3)), (0, 0), 1.6)[
            tile.shape[0]:2 * tile.shape[0], tile.shape[1]:2 * tile.shape[1]].copy()
        tex = world.facade_textures
        self._facade_tex = np.concatenate([tex, tex], axis=2)  # two tiles wide: 40 m of wall
        self._tex_px_per_m = tex.shape[1] / FACADE_TEX_M[0]

    def draw(self, T_enu_camera: np.ndarray, t_us: int) -> tuple[np.ndarray, np.ndarray]:
        """(H, W, 3) float32 RGB in [0, 1] before the weather (shading applied) and (H, W)
        float32 depth along the optical axis [m] (``inf`` for the sky)."""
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
            self._ground(canvas, depth, ground[r0:], inv_z[r0:], r0, sky_end, sky_lo, n_c, d_c)
        # 3. facades, far to near
        self._facades(canvas, depth, shade)
        # 4. objects, far to near
        self._objects(canvas, depth, shade, int(t_us))
        out = canvas.astype(np.float32) * (1.0 / 255.0) * shade[..., None]
        return out, depth

    def _ground(self, canvas: np.ndarray, depth: np.ndarray, band: np.ndarray, inv_z: np.ndarray, r0: int,
                sky_end: int, sky_lo: np.ndarray, n_c: np.ndarray, d_c: float) -> None:
        """The ground on rows ``r0:`` (``band``: where a row's pixels hit it; ``inv_z``: 1/z
        there): base layer times the world-fixed detail texture, faded to the horizon colour."""
        cfg, w = self.cfg, self.world
        R_ce, cam_w, _, _ = self._frame
        R_ec = R_ce.T
        H, W = depth.shape
        z = 1.0 / np.maximum(inv_z, np.float32(1.0 / cfg.max_depth_m))
        depth[r0:] = np.where(band, z, np.inf)
        base = np.empty((H, W, 3), np.float32)
        base[:] = _GRASS_RGB
        self._ground_quads(base, n_c, d_c)
        # hit point relative to the world origin, in texels (float64 for the large offset)
        S = w.ground_tile.shape[0]
        off = np.mod((cam_w[:2] - w.origin_xy) / w.cfg.texture_res_m, S).astype(np.float32)
        hit = (self._rays32[r0:] @ (R_ec[:2].T / w.cfg.texture_res_m).astype(np.float32)) * z[..., None]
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
