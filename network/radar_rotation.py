"""Rotation between two radar scans from their Fourier magnitudes (Fourier-Mellin).

A translation changes only the phase of an image's Fourier transform, a rotation turns its
magnitude by the same angle: ``J(p) = I(R^T p + t)`` gives ``|F_J|(k) = |F_I|(R^T k)``. Resampled
on a polar grid of frequencies, the two magnitude spectra differ by a shift along the angle, which
a circular cross-correlation over the angle finds whatever the translation is (Reddy &
Chatterji 1996; on radar, Checchin et al. 2010). It is a measurement of the radar's own, with no
gyro in it, which is what lets the factor graph estimate the gyro's bias.

The images are the correlation's foreground (``network.radar_correlation``): returns above the
noise floor, masked to the ring of valid ranges with cosine tapers. The ring is symmetric under
rotation, so the mask itself adds nothing that could pull the angle.

The cartesian grid does: its pixels and its interpolation are fixed to the sensor, and their
footprint in the spectrum pulls the angle towards zero. So the scan k+1 is first turned by a
reference yaw (the integrated gyro's), and the spectrum measures only the small residual ``δ``,
whose pull is a small fraction of ``δ`` itself. The measurement is ``yaw_ref + δ``; a gyro error
of ``e`` reaches it as ``(1 - g) e`` with ``g`` the grid's gain near zero, which
``benchmarks/radar_rotation_quality.py`` measures.

Two things bias the raw measurement, and :func:`radar_yaw` undoes both:

* **The grid's pull towards the reference.** Whatever is fixed to the output grid after the turn
  (the square pixel lattice, the ring mask, the FFT) is the same in both spectra and votes for a
  residual of zero: one pass returns ``yaw_ref + (1 - L)(yaw - yaw_ref)`` with a leak ``L`` of
  0.3-0.45 at 256 px x 0.5 m (0.12 at 512 px x 0.25 m) on simulated drives. Each further pass,
  started from the previous answer, multiplies the leak by ``L`` again, so after ``n`` passes
  the gyro error reaches the measurement as ``L^n`` of itself (3 passes: under 0.1) and the
  result is a measurement of the radar's own.
* **The scan's motion distortion.** The sweep takes 250 ms, so each azimuth is seen from its own
  pose. Both scans carry the same distortion, but a static point changes azimuth between them
  (parallax), which gives a displacement of ``(v T)^2 sin(a) / (2 pi r)`` along the motion: at
  second order a rotation of about ``-(v T)^2 / (4 pi r^2)`` (a least-squares fit of a rotation
  to that field): -0.05 deg per frame for 2 m per scan and returns at 20 m. On simulated drives
  the raw measurement's mean error is -0.03 to -0.06 deg/frame, and 0.00 +- 0.01 once both images
  are built with every azimuth moved to the scan's time
  (``hybrid.data.radar.polar_to_cartesian_deskewed``, with the motion a live system has: the
  correlation's translation and the gyro's yaw rate; the true motion does no better).

A third pull remains when scan k+1's *image* is turned (:func:`rotate_image`): its own pixel
lattice turns with its content and votes for a yaw of zero. Drawn turned straight from the polar
scan (``radar_yaw(draw_k1=...)``), the image is resampled once, on the output grid. On three
simulated test drives (140 frames each, deskewed; ``benchmarks/radar_rotation_quality.py``, row
``drawn turned``) the per-frame spread drops from 0.094 / 0.111 / 0.093 to 0.080 / 0.102 /
0.073 deg and the constant part of the error from +0.005 / +0.003 / -0.019 to -0.001 / -0.002 /
-0.016 deg per frame; a scale error of the measured yaw (-5 %, -1 %, -0.8 % of the true yaw on
night, overcast and sunny) is untouched by it, by the deskew and by the start. It is not the
estimator's: on a pure rotation (a simulated scan against itself with its encoder counts turned
by 4-23 counts, 0.26-1.48 deg) the drawn chain recovers the angle to 0.003 deg, slope 0.9999; it
comes with the scene's motion between the scans.

Nothing here has weights or a gradient.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import torch
import torch.nn.functional as F

from network.radar_correlation import foreground, parabola_peak, ring_window, rotate_image
from network.shapes import check_shape

N_ANGLES = 720  # polar bins over [0, pi) (the magnitude of a real image's spectrum is symmetric)
N_RADII = 64
PAD = 2  # zero padding of the FFT: the spectrum sampled finely enough to turn it smoothly
BAND = (0.04, 0.35)  # frequency band [cycles/px]: above the blobs' DC, below the speckle and aliasing
MAX_RESIDUAL_RAD = math.radians(3.0)  # largest residual to the reference yaw that is searched
_EPS = 1e-9


@dataclass
class RotationFit:
    """Per frame: ``yaw`` ``(...)`` [rad] of ``T_k_k1`` and ``sharpness`` ``(...)``: the correlation
    peak's normalised height (1: identical spectra; near 0: no structure to turn)."""

    yaw: torch.Tensor
    sharpness: torch.Tensor


def _polar_grid(px: int, device: torch.device | None) -> torch.Tensor:
    """``(1, R, A, 2)`` sample points of the centred spectrum for ``grid_sample`` (col, row)."""
    theta = torch.arange(N_ANGLES, dtype=torch.float32, device=device) * (math.pi / N_ANGLES)
    rho = torch.linspace(BAND[0], BAND[1], N_RADII, dtype=torch.float32, device=device)
    # frequency (cycles/px) -> index offset from the centre -> [-1, 1] with align_corners=True
    scale = rho[:, None] * px / ((px - 1) / 2.0)
    col = scale * torch.cos(theta)[None, :]
    row = scale * torch.sin(theta)[None, :]
    # the centred spectrum has its zero at index px // 2, not at the middle (px - 1) / 2
    off = (px // 2 - (px - 1) / 2.0) / ((px - 1) / 2.0)
    return torch.stack([col + off, row + off], dim=-1)[None]


def _polar_spectrum(image: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    """``(B, P, P)`` image -> ``(B, R, A)`` log magnitude spectrum on the polar grid, zero-mean
    per radius (each ring of frequencies votes by its pattern, not its energy)."""
    n = PAD * image.shape[-1]
    mag = torch.fft.fftshift(torch.fft.fft2(image, s=(n, n)).abs(), dim=(-2, -1))
    polar = F.grid_sample(torch.log1p(mag)[:, None], grid.expand(image.shape[0], -1, -1, -1),
                          mode="bilinear", padding_mode="zeros", align_corners=True)[:, 0]
    polar = polar - polar.mean(-1, keepdim=True)
    return polar / polar.square().sum(-1, keepdim=True).sqrt().clamp_min(_EPS)


def spectral_rotation(scan_k: torch.Tensor, scan_k1: torch.Tensor, yaw_ref: torch.Tensor,
                      res_m: float, min_range_m: float, max_range_m: float) -> RotationFit:
    """Yaw of ``T_k_k1`` [rad] from cartesian radar images, searched around ``yaw_ref``.

    Args:
        scan_k, scan_k1: ``(..., P, P)`` cartesian power images of scans k and k+1.
        yaw_ref: ``(...)`` reference yaw of ``T_k_k1`` [rad] (radar frame, about z down); the
            result is independent of it up to the grid's small pull (module docstring).
        res_m: image resolution [m/px].
        min_range_m, max_range_m: ring of ranges with returns [m].
    Returns:
        :class:`RotationFit` with ``(...)`` tensors, computed without gradient in float32.
    """
    px = scan_k.shape[-1]
    check_shape("scan_k", scan_k, (None,) * (scan_k.dim() - 2) + (px, px), "(..., P, P)")
    check_shape("scan_k1", scan_k1, tuple(scan_k.shape), "like scan_k")
    check_shape("yaw_ref", yaw_ref, tuple(scan_k.shape[:-2]), "(...)")
    lead = scan_k.shape[:-2]
    with torch.no_grad():
        a = scan_k.reshape(-1, px, px).float()
        ref = yaw_ref.reshape(-1).float()
        b = rotate_image(scan_k1.reshape(-1, px, px).float(), ref)
        window = ring_window(px, res_m, min_range_m, max_range_m, device=a.device)
        a, b = foreground(a, window), foreground(b, window)
        grid = _polar_grid(PAD * px, a.device)
        pa, pb = _polar_spectrum(a, grid), _polar_spectrum(b, grid)
        # circular correlation over the angle, summed over the radii: c[s] = Σ pa(θ + s) pb(θ)
        corr = torch.fft.irfft(torch.fft.rfft(pa, dim=-1) * torch.fft.rfft(pb, dim=-1).conj(),
                               n=N_ANGLES, dim=-1).sum(-2) / N_RADII
        reach = int(math.ceil(MAX_RESIDUAL_RAD / (math.pi / N_ANGLES)))
        near = torch.cat([corr[:, -reach - 1:], corr[:, :reach + 2]], dim=-1)  # shifts -reach-1 .. reach+1
        inner = near[:, 1:-1]
        peak, arg = inner.max(dim=-1)
        rows = torch.arange(near.shape[0], device=near.device)
        offset, _ = parabola_peak(near[rows, arg], peak, near[rows, arg + 2])
        shift = (arg - reach).float() + offset  # in angle bins
        # |F| of b turned by +δ in the image is |F| of a: the spectrum's angle runs against the
        # image's yaw (rows grow along -x), so the residual is +shift bins
        delta = shift * (math.pi / N_ANGLES)
        yaw = ref + delta
    return RotationFit(yaw.reshape(lead).to(scan_k.dtype), peak.reshape(lead).to(scan_k.dtype))


YAW_MIN_RANGE_M = 15.0  # near returns turn by a pixel only at large angles; from 15 m the yaw is sharper
YAW_PASSES = 3  # passes of spectral_rotation, each from the last answer: the reference leaks as L^3
# Per-frame sigma = YAW_SIGMA_PER_BLUNTNESS_RAD_PER_M * res_m * (1 - sharpness), at least
# YAW_SIGMA_MIN_RAD (benchmarks/radar_rotation_quality.py, deskewed images, simulated validation
# drives val/fog-proc1000-s203 and val/overcast-demo20210902-1000-1000-s41). At 256 px x 0.5 m the
# error's robust spread (1.4826 MAD) per quartile of sharpness was 0.25 deg x (1 - sharpness); its
# tails (a few % of frames beyond 0.3 deg) made the NEES 1.25-2.1 with that, hence 0.33 deg. At
# 512 px x 0.25 m the same sharpness came with about half the error (NEES 0.2 with 0.33 deg):
# the sigma scales with the pixel.
YAW_SIGMA_PER_BLUNTNESS_RAD_PER_M = math.radians(0.66)
YAW_SIGMA_MIN_RAD = math.radians(0.03)


@dataclass
class RadarYaw:
    """Per frame: ``yaw`` ``(...)`` [rad] of ``T_k_k1``, its ``sigma`` ``(...)`` [rad] and the last
    pass's ``sharpness`` ``(...)`` (see :class:`RotationFit`)."""

    yaw: torch.Tensor
    sigma: torch.Tensor
    sharpness: torch.Tensor


def yaw_sigma(sharpness: torch.Tensor, res_m: float) -> torch.Tensor:
    """Per-frame sigma [rad] of :func:`radar_yaw` from its sharpness ``(...)`` on images of
    ``res_m`` [m/px]."""
    per_bluntness = YAW_SIGMA_PER_BLUNTNESS_RAD_PER_M * res_m
    return (per_bluntness * (1.0 - sharpness)).clamp_min(YAW_SIGMA_MIN_RAD)


def radar_yaw(scan_k: torch.Tensor, scan_k1: torch.Tensor | None, yaw_ref: torch.Tensor, res_m: float,
              max_range_m: float, min_range_m: float = YAW_MIN_RANGE_M,
              passes: int = YAW_PASSES,
              draw_k1: Callable[[float], torch.Tensor] | None = None) -> RadarYaw:
    """The radar's own yaw of ``T_k_k1`` [rad], with a per-frame sigma.

    :func:`spectral_rotation` run ``passes`` times, each pass turning scan k+1 by the previous
    answer (the first by ``yaw_ref``), so that the reference reaches the result only as ``L^passes``
    (module docstring). For a measurement free of motion distortion, pass deskewed images
    (``hybrid.data.radar.polar_to_cartesian_deskewed``).

    Args:
        scan_k, scan_k1: ``(..., P, P)`` cartesian power images of scans k and k+1.
        yaw_ref: ``(...)`` starting yaw [rad] (the integrated gyro's; 0 or a coarse search without
            one: then use more passes, the pull is a third of the residual per pass).
        res_m: image resolution [m/px].
        max_range_m, min_range_m: the ring of ranges used [m].
        passes: number of passes, >= 1.
        draw_k1: instead of ``scan_k1``, a function that draws scan k+1's image turned by a yaw
            [rad] straight from its polar scan (``J(p) = I(R(yaw)^T p)``,
            ``hybrid.data.radar.polar_to_cartesian_deskewed(..., output_yaw_rad=yaw)``): one
            resampling instead of two, so the image's own pixel lattice is not turned with its
            content and cannot vote for a yaw of zero (one frame at a time: ``(P, P)`` images).
    Returns:
        :class:`RadarYaw` of ``(...)`` tensors, computed without gradient.
    """
    if passes < 1:
        raise ValueError(f"radar_yaw: passes must be >= 1, got {passes}")
    if (scan_k1 is None) == (draw_k1 is None):
        raise ValueError("radar_yaw: give scan_k1 or draw_k1, not both")
    yaw = yaw_ref
    for _ in range(passes):
        if draw_k1 is None:
            fit = spectral_rotation(scan_k, scan_k1, yaw, res_m, min_range_m, max_range_m)
            yaw = fit.yaw
        else:
            turned = draw_k1(float(yaw)).to(scan_k.dtype)
            fit = spectral_rotation(scan_k, turned, torch.zeros_like(yaw), res_m, min_range_m, max_range_m)
            yaw = yaw + fit.yaw
    return RadarYaw(yaw, yaw_sigma(fit.sharpness, res_m), fit.sharpness)
