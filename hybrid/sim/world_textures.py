"""The appearance of the simulated world: a tileable ground detail texture and a bank of facade
textures (walls with a grid of windows), drawn from the world's generator."""
from __future__ import annotations

import numpy as np

from hybrid.sim.sensor_config import WorldConfig

FACADE_TEX_HW = (256, 256)  # texture size [px] covering FACADE_TEX_M
FACADE_TEX_M = (20.0, 20.0)  # height, width of wall covered by one facade texture [m]
N_FACADE_TEX = 10


def periodic_noise(rng: np.random.Generator, size: int, sigmas_px: tuple[float, ...],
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


def facade_texture(rng: np.random.Generator) -> np.ndarray:
    """One facade texture (H, W, 3) uint8 RGB: wall colour, noise, a grid of windows."""
    h, w = FACADE_TEX_HW
    px_per_m = h / FACADE_TEX_M[0]
    base = np.array(rng.choice([(150, 80, 60), (170, 160, 140), (120, 120, 125), (200, 190, 170),
                                (90, 100, 110), (160, 120, 90)]), float)
    base = base * rng.uniform(0.8, 1.15)
    noise = periodic_noise(rng, max(h, w), (0.6, 2.0, 6.0), (0.5, 0.35, 0.3))[:h, :w]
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


def world_textures(cfg: WorldConfig, rng: np.random.Generator) -> dict:
    """The world's ``ground_tile`` (S, S) float32 gain around 1 with occasional darker patches
    (stains, cracks), tileable, and its bank of ``facade_textures`` (NT, 256, 256, 3) uint8."""
    tile = periodic_noise(rng, cfg.texture_px, (0.7, 2.0, 6.0, 18.0), (0.45, 0.4, 0.35, 0.3))
    tile = 1.0 + 0.22 * np.tanh(tile)
    facades = np.stack([facade_texture(rng) for _ in range(N_FACADE_TEX)])
    return dict(ground_tile=tile.astype(np.float32), facade_textures=facades)
