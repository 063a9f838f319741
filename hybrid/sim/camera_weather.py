"""The weather of a simulated camera image (:class:`~hybrid.sim.weather.WeatherParams`):
illumination and headlight cone, depth-dependent fog, contrast veil, sun glare, falling
particles, persistent lens blobs, optical blur, shot and read noise, quantisation (step 6 of
``hybrid/sim/camera.py``'s docstring)."""
from __future__ import annotations

import cv2
import numpy as np

from hybrid.sim.config import sensor_rng
from hybrid.sim.sensor_config import CameraSimConfig
from hybrid.sim.weather import WeatherParams


class CameraWeather:
    """The weather of one camera: what is fixed per drive (headlight cone, lens blobs from the
    world's ``seed``, glare) is made once; :meth:`apply` adds it and the per-frame effects."""

    def __init__(self, seed: int, cfg: CameraSimConfig, weather: WeatherParams, rays: np.ndarray) -> None:
        self.seed, self.cfg, self.weather = seed, cfg, weather
        self._rays = rays
        self._lens = self._lens_mask()
        self._headlight_cone = self._headlight()
        self._glare_img = self._glare_image()
        self._noise_field: np.ndarray | None = None
        self._scale = cfg.width / 320.0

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
        rng = sensor_rng(self.seed, f"camera/lens/{wx.name}")
        s = cfg.width / 320.0
        mask = np.zeros((cfg.height, cfg.width), np.float32)
        for _ in range(wx.lens_blobs):
            cx, cy = rng.uniform(0, cfg.width), rng.uniform(0, cfg.height)
            r = rng.uniform(*wx.lens_blob_px) * s
            ax = (r, r * rng.uniform(0.6, 1.0))
            cv2.ellipse(mask, (int(cx), int(cy)), (int(ax[0]), int(ax[1])), rng.uniform(0, 180),
                        0, 360, 1.0, -1)
        return cv2.GaussianBlur(mask, (0, 0), 2.0 * s)

    def apply(self, rgb: np.ndarray, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The weather on a drawn frame (``rgb`` (H, W, 3) float in [0, 1], ``depth`` (H, W) [m]):
        the (H, W, 3) uint8 image. ``rng`` draws the per-frame randomness (particles, noise)."""
        wx = self.weather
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
            field_rng = sensor_rng(self.seed, "camera/noise")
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
        """Falling rain streaks or snow flakes over the image, drawn fresh for every frame."""
        wx = self.weather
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
