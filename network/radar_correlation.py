"""Translation between two radar scans at a known rotation, by dense cross-correlation.

With the frame's rotation known (the integrated gyro's yaw, ``network.prior``), what remains
between the cartesian images of scans k and k+1 is a shift: a static point seen at ``p_k1`` in
scan k+1 is at ``p_k = R p_k1 + t`` in scan k (``T_k_k1``). Rotating image k+1 by ``R``,
``J(p) = I_k1(R^T p)``, gives ``J(p) = I_k(p + t)``, so the cross-correlation
``C(s) = Σ_p I_k(p + s) J(p)`` peaks at ``s = t``. Every return of the scan votes, not only the
matched keypoints, which is what makes the estimate precise: the peak is located to a fraction
of a pixel by a parabola through its neighbours in each axis (the classical FFT radar odometry
of Checchin et al. 2010 and PhaRaO, with the rotation from the gyro instead of a Fourier-Mellin
search). Both scans carry the same motion distortion at constant velocity, so it largely
cancels; undoing it per azimuth did not change the error on simulated drives.

Before correlating, each image keeps only what stands out of its noise floor
(``max(I - median - k·MAD, 0)`` over the ring of valid ranges), is masked to that ring
(``min_range_m`` .. ``max_range_m``, a cosine taper at both ends so that the mask's edge, fixed to
the sensor, does not correlate at zero shift) and is zero-padded to twice its side (no circular
wrap). The peak is searched within ``max_shift_m``.

The result is a prior, not a learned quantity: nothing here has weights, and the gradient of
the network does not flow through the peak search. Its quality numbers (normalised peak
height, the peak's ratio to the best value outside its neighbourhood, and the parabola's
curvature) go to the fusion and the heads with the pose, so that a scan without structure (fog,
an empty field) can be told from a sharp match.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from network.config import ModelConfig
from network.shapes import check_shape

MIN_RANGE_M = 2.5  # the reader zeroes the first 2.5 m of every scan (Boreas convention)
N_CORRELATION_QUALITY = 3  # [normalised peak, peak / best outside the peak, curvature-sigma m]
NOISE_MAD_FACTOR = 3.0  # returns kept above median + this many MADs of the ring
TAPER_M = 4.0  # width of the cosine taper at both ends of the range ring [m]
_EPS = 1e-9


@dataclass
class CorrelationFit:
    """Per frame: translation ``(..., 2)`` [m] of ``T_k_k1`` (radar frame x forward, y right)
    and quality ``(..., N_CORRELATION_QUALITY)``."""

    translation: torch.Tensor
    quality: torch.Tensor


def ring_window(px: int, res_m: float, min_range_m: float, max_range_m: float,
                device: torch.device | None = None) -> torch.Tensor:
    """``(P, P)`` weights in [0, 1]: 1 inside the ring of valid ranges, cosine tapers at its ends."""
    centre = px / 2.0 - 0.5
    idx = torch.arange(px, dtype=torch.float32, device=device)
    x = (centre - idx)[:, None] * res_m
    y = (idx - centre)[None, :] * res_m
    r = torch.sqrt(x * x + y * y)
    inner = ((r - min_range_m) / TAPER_M).clamp(0.0, 1.0)
    outer = ((max_range_m - r) / TAPER_M).clamp(0.0, 1.0)
    return (0.5 - 0.5 * torch.cos(torch.pi * inner)) * (0.5 - 0.5 * torch.cos(torch.pi * outer))


def rotate_image(image: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
    """``J(p) = I(R(yaw)^T p)`` about the image centre (the radar): image ``(B, P, P)``, yaw ``(B,)``.

    In pixel terms ``x = -row``, ``y = col`` (``network.kabsch``), so for an output pixel at
    ``(x, y)`` the source is ``(c x + s y, -s x + c y)``; ``grid_sample`` takes ``(col, row)``
    normalised to [-1, 1] (``align_corners=True``: -1 and 1 are the outer pixel centres).
    """
    px = image.shape[-1]
    lin = torch.linspace(-1.0, 1.0, px, dtype=image.dtype, device=image.device)
    row, col = torch.meshgrid(lin, lin, indexing="ij")
    x, y = -row, col  # normalised radar coordinates of each output pixel
    c = torch.cos(yaw)[:, None, None]
    s = torch.sin(yaw)[:, None, None]
    src_x = c * x + s * y
    src_y = -s * x + c * y
    grid = torch.stack([src_y, -src_x], dim=-1)  # (B, P, P, 2) as (col, row)
    return F.grid_sample(image[:, None], grid, mode="bilinear", padding_mode="zeros",
                         align_corners=True)[:, 0]


def foreground(image: torch.Tensor, window: torch.Tensor) -> torch.Tensor:
    """Returns above the noise floor of the ring, zero-mean over the ring, times the window."""
    inside = window > 0.5
    ring = image[:, inside]  # (B, M)
    med = ring.median(dim=-1).values
    mad = (ring - med[:, None]).abs().median(dim=-1).values
    floor = (med + NOISE_MAD_FACTOR * mad)[:, None, None]
    fg = (image - floor).clamp_min(0.0) * window
    mean = (fg * window).sum((-1, -2), keepdim=True) / window.sum().clamp_min(_EPS)
    return (fg - mean) * window


def parabola_peak(left: torch.Tensor, mid: torch.Tensor, right: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Vertex offset in (-0.5, 0.5) px and the (positive) curvature of the parabola through 3 values."""
    curv = (left - 2.0 * mid + right).neg().clamp_min(_EPS)
    offset = (0.5 * (right - left) / curv).clamp(-0.5, 0.5)
    return offset, curv


def correlation_translation(scan_k: torch.Tensor, scan_k1: torch.Tensor, yaw: torch.Tensor,
                            res_m: float, min_range_m: float, max_range_m: float,
                            max_shift_m: float) -> CorrelationFit:
    """Translation of ``T_k_k1`` from cartesian radar images at the rotation ``yaw``.

    Args:
        scan_k, scan_k1: ``(..., P, P)`` cartesian power images of scans k and k+1.
        yaw: ``(...)`` yaw of ``T_k_k1`` [rad] (radar frame, about z down).
        res_m: image resolution [m/px].
        min_range_m, max_range_m: ring of ranges with returns [m].
        max_shift_m: the largest translation searched [m].
    Returns:
        :class:`CorrelationFit` with ``(..., 2)`` and ``(..., N_CORRELATION_QUALITY)``; computed
        without gradient in float32.
    """
    check_shape("scan_k", scan_k, (None,) * (scan_k.dim() - 2) + (scan_k.shape[-1], scan_k.shape[-1]), "(..., P, P)")
    check_shape("scan_k1", scan_k1, tuple(scan_k.shape), "like scan_k")
    check_shape("yaw", yaw, tuple(scan_k.shape[:-2]), "(...)")
    lead, px = scan_k.shape[:-2], scan_k.shape[-1]
    with torch.no_grad():
        a = scan_k.reshape(-1, px, px).float()
        b = rotate_image(scan_k1.reshape(-1, px, px).float(), yaw.reshape(-1).float())
        window = ring_window(px, res_m, min_range_m, max_range_m, device=a.device)
        a, b = foreground(a, window), foreground(b, window)
        n = 2 * px
        fa = torch.fft.rfft2(a, s=(n, n))
        fb = torch.fft.rfft2(b, s=(n, n))
        corr = torch.fft.irfft2(fa * fb.conj(), s=(n, n))  # corr[d] = Σ a(p + d) b(p), d mod n
        norm = (a.square().sum((-1, -2)) * b.square().sum((-1, -2))).sqrt().clamp_min(_EPS)
        corr = torch.fft.fftshift(corr, dim=(-2, -1)) / norm[:, None, None]  # zero shift at (px, px)
        reach = max(1, int(round(max_shift_m / res_m)))
        sub = corr[:, px - reach - 1:px + reach + 2, px - reach - 1:px + reach + 2]  # 1 px margin
        inner = sub[:, 1:-1, 1:-1]
        m = inner.shape[-1]
        flat = inner.reshape(inner.shape[0], -1)
        peak, arg = flat.max(dim=-1)
        i, j = arg // m + 1, arg % m + 1  # in sub
        rows = torch.arange(sub.shape[0], device=sub.device)
        up, down = sub[rows, i - 1, j], sub[rows, i + 1, j]
        left, right = sub[rows, i, j - 1], sub[rows, i, j + 1]
        d_row, c_row = parabola_peak(up, peak, down)
        d_col, c_col = parabola_peak(left, peak, right)
        shift_row = (i - 1 - reach).float() + d_row
        shift_col = (j - 1 - reach).float() + d_col
        # corr[d] peaks at d = t in pixels: +1 row is -res in x, +1 column is +res in y
        t = torch.stack([-shift_row * res_m, shift_col * res_m], dim=-1)
        # quality: the peak against everything farther than 2 px from it
        ii = torch.arange(m, device=sub.device)
        far = ((ii[None, :, None] - (i - 1)[:, None, None]).abs() > 2) | \
              ((ii[None, None, :] - (j - 1)[:, None, None]).abs() > 2)
        second = torch.where(far, inner, torch.full_like(inner, -1.0)).reshape(inner.shape[0], -1).max(-1).values
        ratio = peak / second.clamp_min(1e-3)
        sigma_px = (peak / (0.5 * (c_row + c_col))).clamp_min(_EPS).sqrt()
        quality = torch.stack([peak, ratio.clamp(max=10.0), (sigma_px * res_m).clamp(max=10.0)], dim=-1)
    return CorrelationFit(t.reshape(*lead, 2).to(scan_k.dtype),
                          quality.reshape(*lead, N_CORRELATION_QUALITY).to(scan_k.dtype))


def model_correlation(cfg: ModelConfig, scan_k: torch.Tensor, scan_k1: torch.Tensor,
                      yaw: torch.Tensor) -> CorrelationFit:
    """:func:`correlation_translation` with a model's settings: its image resolution, the ring
    from :data:`MIN_RANGE_M` to ``radar_max_range_m`` (0: half the image side) and
    ``radar_correlation_max_shift_m``."""
    max_range_m = cfg.radar_max_range_m or 0.5 * cfg.radar_px * cfg.radar_res_m
    return correlation_translation(scan_k, scan_k1, yaw, cfg.radar_res_m, MIN_RANGE_M, max_range_m,
                                   cfg.radar_correlation_max_shift_m)
