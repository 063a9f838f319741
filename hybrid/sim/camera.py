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

import numpy as np

from hybrid.errors import SimulationError
from hybrid.geometry import inverse
from hybrid.sim.camera_scene import SceneRenderer
from hybrid.sim.camera_weather import CameraWeather
from hybrid.sim.sensor_config import CameraSimConfig
from hybrid.sim.weather import WeatherParams
from hybrid.sim.world import World


class CameraSimulator:
    """Renders RGB images and depth maps of ``world`` for a camera at ``T_applanix_camera``:
    the scene (``camera_scene.py``), then the weather (``camera_weather.py``)."""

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
        rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T  # (H, W, 3), z = 1
        self._scene = SceneRenderer(world, cfg, weather, K, self.T_camera_applanix, rays)
        self._weather = CameraWeather(world.seed, cfg, weather, rays)

    def render(self, T_enu_camera: np.ndarray, t_us: int, rng: np.random.Generator) -> np.ndarray:
        """(H, W, 3) uint8 RGB image at camera pose ``T_enu_camera`` (4, 4) and stamp ``t_us``.

        ``rng`` draws the per-frame randomness (particles, noise); the scene and the lens blobs
        are fixed by the world's seed.
        """
        rgb, depth = self._scene.draw(T_enu_camera, t_us)
        return self._weather.apply(rgb, depth, rng)

    def render_depth(self, T_enu_camera: np.ndarray, t_us: int) -> np.ndarray:
        """(H, W) float32 depth along the optical axis [m]; ``inf`` where the ray sees the sky."""
        return self._scene.draw(T_enu_camera, t_us)[1]
