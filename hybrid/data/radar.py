"""Boreas Navtech radar scans: polar PNG codec and polar -> cartesian projection.

PNG layout (DESIGN §4), one grayscale row per azimuth, ``A`` rows, ``11 + R`` columns:

* columns 0-7: the azimuth's int64 µs stamp as 8 little-endian bytes (how pyboreas reads them),
* columns 8-9: uint16 encoder count, little-endian; azimuth [rad] = count * 2 pi / 5600,
* column 10: valid flag (255 valid, 0 invalid),
* columns 11..: power as uint8 (power = value / 255).

Range of bin ``b`` [m] = ``b * range_res_m + range_offset_m`` (Boreas: ``RADAR_RANGE_OFFSET_M``;
the readers of other layouts, :mod:`hybrid.data.layouts`, set their dataset's). The scan stamp is the stamp of
azimuth ``floor(A / 2) - 1`` (azimuth 199 of 400). The range resolution is not stored in the PNG:
it comes from the sequence (``metadata.yaml`` or Boreas's date rule, see
:func:`hybrid.data.sequence.radar_range_res_m`).

Cartesian image (ARCHITECTURE.md): pixel (i, j) of a ``(P, P)`` image at ``res`` m/px is the
radar-frame point ``x = (P/2 - 0.5 - i) res`` (forward up), ``y = (j - P/2 + 0.5) res`` (right is
right); azimuth ``a`` points at ``r (cos a, sin a)``.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from hybrid.constants import (
    RADAR_ENCODER_SIZE,
    RADAR_META_COLS,
    RADAR_MIN_RANGE_M,
    RADAR_RANGE_OFFSET_M,
    RADAR_VALID_FLAG,
)
from hybrid.data.fileio import decode_image_source, write_bytes_atomic
from hybrid.errors import DataError, SyncError

_TWO_PI = 2.0 * np.pi
_STAMP_BYTES = 8


def scan_stamp_index(num_azimuths: int) -> int:
    """Index of the azimuth whose stamp is the scan stamp: ``floor(A / 2) - 1``."""
    return max(num_azimuths // 2 - 1, 0)


@dataclass(frozen=True, eq=False)
class RadarScan:
    """One radar revolution in polar form.

    Attributes:
        t_us: scan stamp [µs] = ``azimuth_t_us[floor(A/2) - 1]``.
        azimuth_t_us: (A,) int64 stamp of each azimuth [µs], strictly increasing.
        encoder: (A,) uint16 encoder counts (0..5599).
        valid: (A,) bool, azimuth carries data.
        power: (A, R) uint8 return power, 255 = full scale.
        range_res_m: range bin size [m].
        range_offset_m: range of bin 0 [m] (Boreas -0.31 m; the Oxford SDK's bin centres +res/2).
    """

    t_us: int
    azimuth_t_us: np.ndarray
    encoder: np.ndarray
    valid: np.ndarray
    power: np.ndarray
    range_res_m: float
    range_offset_m: float = RADAR_RANGE_OFFSET_M

    def __post_init__(self) -> None:
        power = np.asarray(self.power)
        if power.ndim != 2 or power.dtype != np.uint8:
            raise DataError(f"RadarScan.power: expected (A, R) uint8, got {power.shape} {power.dtype}")
        num_az = power.shape[0]
        for name, dtype in (("azimuth_t_us", np.int64), ("encoder", np.uint16), ("valid", np.bool_)):
            arr = np.asarray(getattr(self, name))
            if arr.shape != (num_az,) or arr.dtype != dtype:
                raise DataError(f"RadarScan.{name}: expected ({num_az},) {np.dtype(dtype)}, "
                                f"got {arr.shape} {arr.dtype}")
        if not self.range_res_m > 0:
            raise DataError(f"RadarScan.range_res_m must be > 0 m, got {self.range_res_m}")

    @classmethod
    def from_azimuths(cls, azimuth_t_us: np.ndarray, encoder: np.ndarray, power: np.ndarray,
                      range_res_m: float, valid: np.ndarray | None = None) -> "RadarScan":
        """Build a scan, deriving ``t_us`` from the azimuth stamps (the simulator's entry point)."""
        azimuth_t_us = np.asarray(azimuth_t_us, dtype=np.int64)
        valid = np.ones(len(azimuth_t_us), bool) if valid is None else np.asarray(valid, bool)
        return cls(int(azimuth_t_us[scan_stamp_index(len(azimuth_t_us))]), azimuth_t_us,
                   np.asarray(encoder, dtype=np.uint16), valid, np.asarray(power, np.uint8),
                   float(range_res_m))

    @property
    def num_azimuths(self) -> int:
        return int(self.power.shape[0])

    @property
    def num_bins(self) -> int:
        return int(self.power.shape[1])

    @property
    def azimuths_rad(self) -> np.ndarray:
        """(A,) float64 azimuth of each row [rad] from the encoder counts."""
        return self.encoder.astype(np.float64) * (_TWO_PI / RADAR_ENCODER_SIZE)

    @property
    def ranges_m(self) -> np.ndarray:
        """(R,) float64 range of each bin [m]."""
        return np.arange(self.num_bins) * self.range_res_m + self.range_offset_m


# --- PNG codec ------------------------------------------------------------------------------

def encode_radar_png(path: str | Path, scan: RadarScan) -> None:
    """Write ``scan`` as a Boreas polar PNG (atomic). The file name is the caller's choice
    (Boreas: ``radar/<scan.t_us>.png``)."""
    img = radar_scan_pixels(scan)
    # No PNG row filter: on radar power rows it gives ~10 % smaller files than OpenCV's default
    # (SUB) and decodes 30-50 % faster (benchmarks/bench_reader.py); still lossless.
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE])
    if not ok:  # pragma: no cover - OpenCV cannot fail on a valid uint8 image
        raise DataError(f"{path}: OpenCV could not encode the radar PNG")
    write_bytes_atomic(path, buf.tobytes())


def decode_radar_png(source: str | Path | bytes | np.ndarray, range_res_m: float,
                     expected_bins: int | None = None) -> RadarScan:
    """Read a Boreas polar radar scan (lossless inverse of :func:`encode_radar_png`).

    Args:
        source: the PNG file, its bytes, or the decoded ``(A, 11 + R)`` uint8 pixel rows (as a
            ROS ``sensor_msgs/Image`` carries them, :mod:`hybrid.ros.messages`).
        range_res_m: range bin size [m] of the sequence.
        expected_bins: number of range bins the sequence declares, if known.

    Raises:
        DataError: missing, corrupt or truncated file, not grayscale, fewer than 11 columns,
            wrong number of range bins, a valid flag other than 0/255, encoder count >= 5600.
        SyncError: azimuth stamps not strictly increasing.
    """
    img, where = decode_image_source(source, "radar", "scan")
    if img.ndim != 2 or img.dtype != np.uint8:
        raise DataError(f"{where}: radar PNG must be 8-bit grayscale, got shape {img.shape} "
                        f"{img.dtype}")
    num_az, width = img.shape
    if width < RADAR_META_COLS:
        raise DataError(f"{where}: radar PNG has {width} columns, expected at least "
                        f"{RADAR_META_COLS} metadata columns plus range bins")
    num_bins = width - RADAR_META_COLS
    if expected_bins is not None and num_bins != expected_bins:
        raise DataError(f"{where}: radar PNG has {num_bins} range bins ({width} columns), "
                        f"expected {expected_bins} bins ({expected_bins + RADAR_META_COLS} columns)")
    meta = np.ascontiguousarray(img[:, :RADAR_META_COLS])
    azimuth_t_us = meta[:, :_STAMP_BYTES].copy().view("<i8").reshape(num_az).astype(np.int64)
    encoder = meta[:, 8:10].copy().view("<u2").reshape(num_az).astype(np.uint16)
    flags = meta[:, 10]
    bad_flag = (flags != RADAR_VALID_FLAG) & (flags != 0)
    if np.any(bad_flag):
        row = int(np.argmax(bad_flag))
        raise DataError(f"{where}: azimuth row {row} has valid flag {int(flags[row])}, "
                        f"expected {RADAR_VALID_FLAG} (valid) or 0")
    check_encoder_counts(where, encoder)
    check_azimuth_stamps(where, azimuth_t_us, "µs")
    return RadarScan(int(azimuth_t_us[scan_stamp_index(num_az)]), azimuth_t_us, encoder,
                     flags == RADAR_VALID_FLAG, np.ascontiguousarray(img[:, RADAR_META_COLS:]),
                     float(range_res_m))


def check_encoder_counts(where: str | Path, encoder: np.ndarray) -> None:
    """Every azimuth row's encoder count below one turn (DataError naming the row)."""
    if np.any(encoder >= RADAR_ENCODER_SIZE):
        row = int(np.argmax(encoder >= RADAR_ENCODER_SIZE))
        raise DataError(f"{where}: azimuth row {row} has encoder count {int(encoder[row])}, "
                        f"expected < {RADAR_ENCODER_SIZE}")


def check_azimuth_stamps(where: str | Path, stamps: np.ndarray, unit: str) -> None:
    """Azimuth stamps strictly increasing (SyncError naming the row and both stamps in ``unit``)."""
    steps = np.diff(stamps)
    if np.any(steps <= 0):
        row = int(np.argmax(steps <= 0)) + 1
        raise SyncError(f"{where}: azimuth row {row} stamp {int(stamps[row])} {unit} is not after "
                        f"row {row - 1} ({int(stamps[row - 1])} {unit}); expected strictly "
                        f"increasing azimuth stamps")


def radar_scan_pixels(scan: RadarScan) -> np.ndarray:
    """The ``(A, 11 + R)`` uint8 pixel rows of the Boreas radar PNG of ``scan`` (stamp, encoder
    count, valid flag, power per azimuth): what the PNG stores and a ROS radar image carries."""
    num_az = scan.num_azimuths
    img = np.empty((num_az, RADAR_META_COLS + scan.num_bins), dtype=np.uint8)
    img[:, :_STAMP_BYTES] = scan.azimuth_t_us.astype("<i8").view(np.uint8).reshape(num_az, 8)
    img[:, 8:10] = scan.encoder.astype("<u2").view(np.uint8).reshape(num_az, 2)
    img[:, 10] = np.where(scan.valid, RADAR_VALID_FLAG, 0).astype(np.uint8)
    img[:, RADAR_META_COLS:] = scan.power
    return img


# --- polar -> cartesian ---------------------------------------------------------------------

@functools.lru_cache(maxsize=16)
def _cartesian_geometry(num_bins: int, range_res_m: float, cart_px: int, cart_res_m: float,
                        range_offset_m: float = RADAR_RANGE_OFFSET_M) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Per output pixel (each (P, P) float32): fractional range bin, azimuth in encoder counts
    [0, 5600), and zeros (the row coordinate of the lookup table in :func:`_azimuth_map`); plus
    the number of leading range bins the image reads."""
    centre = cart_px / 2.0 - 0.5
    idx = np.arange(cart_px, dtype=np.float64)
    x_m = (centre - idx)[:, None] * cart_res_m  # row i -> forward
    y_m = (idx - centre)[None, :] * cart_res_m  # column j -> right
    range_m = np.hypot(x_m, y_m)
    angle_counts = np.mod(np.arctan2(y_m, x_m), _TWO_PI) * (RADAR_ENCODER_SIZE / _TWO_PI)
    bin_f = ((range_m - range_offset_m) / range_res_m).astype(np.float32)
    bin_f[bin_f > num_bins - 1] = -1.0  # beyond the last bin: outside (border value 0)
    used_bins = min(num_bins, int(np.ceil(float(bin_f.max()))) + 2)
    arrays = (bin_f, np.mod(angle_counts, RADAR_ENCODER_SIZE).astype(np.float32),
              np.zeros((cart_px, cart_px), np.float32))
    for arr in arrays:
        arr.setflags(write=False)
    return arrays + (used_bins,)


@functools.lru_cache(maxsize=8)
def _azimuth_map(encoder_bytes: bytes, cart_px: int, cart_res_m: float, num_bins: int,
                 range_res_m: float) -> tuple[np.ndarray, np.ndarray | None]:
    """Fractional azimuth row (P, P) float32 of each pixel for the measured encoder counts.

    Rows index a polar image whose rows are sorted by angle from the first (smallest-angle)
    azimuth (``order``, None when the encoder already increases through the sweep) with its
    row 0 repeated as row A (wrap-around), so interpolating between the last and the first
    azimuth is an ordinary bilinear step of ``cv2.remap``.

    The row of an angle is piecewise linear between the measured azimuths, whose angles are
    integer encoder counts; a lookup table over the 5600 counts (+1) is therefore exact under
    linear interpolation and is evaluated for all pixels by one ``cv2.remap``.
    """
    encoder = np.frombuffer(encoder_bytes, dtype=np.uint16).astype(np.int64)
    num_az = len(encoder)
    rel = np.mod(encoder - encoder[0], RADAR_ENCODER_SIZE)  # counts swept since row 0
    order = np.argsort(rel, kind="stable")
    knots = np.append(rel[order], RADAR_ENCODER_SIZE).astype(np.float64)
    lut = np.interp(np.arange(RADAR_ENCODER_SIZE + 1, dtype=np.float64), knots,
                    np.arange(num_az + 1, dtype=np.float64)).astype(np.float32)
    lut = np.stack([lut, lut])  # two rows: bilinear lookups at row 0 stay off the border path
    _, angle_counts, zeros, _ = _cartesian_geometry(num_bins, range_res_m, cart_px, cart_res_m)
    rel_px = angle_counts - np.float32(encoder[0])
    rel_px[rel_px < 0] += np.float32(RADAR_ENCODER_SIZE)
    row_f = cv2.remap(lut, rel_px, zeros, interpolation=cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE)
    row_f.setflags(write=False)
    if np.array_equal(order, np.arange(num_az)):
        return row_f, None
    order.setflags(write=False)
    return row_f, order


def _remap_polar(power: np.ndarray, valid: np.ndarray, range_res_m: float, bin_f: np.ndarray,
                 row_f: np.ndarray, zero_min_range: bool) -> np.ndarray:
    """Sample the polar power table ``(A, B)`` uint8 (rows by angle; invalid rows zero) at the
    fractional ``(bin_f, row_f)`` of each output pixel: [0, 1] float32. A row A, a copy of row
    0, closes the turn so that pixels between the last azimuth and the first interpolate."""
    num_az, used_bins = power.shape
    polar = np.empty((num_az + 1, used_bins), dtype=np.float32)
    np.multiply(power, np.float32(1.0 / 255.0), out=polar[:num_az])
    if not np.all(valid):
        polar[:num_az][~valid] = 0.0
    if zero_min_range:
        polar[:, : int(round(RADAR_MIN_RANGE_M / range_res_m))] = 0.0
    polar[num_az] = polar[0]
    return cv2.remap(polar, bin_f, row_f, interpolation=cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)


def polar_to_cartesian(scan: RadarScan, cart_px: int, cart_res_m: float,
                       zero_min_range: bool = True) -> np.ndarray:
    """Project a polar scan to the cartesian radar image of ARCHITECTURE.md.

    Each output pixel's angle is mapped onto the measured azimuth list; the value is interpolated
    linearly between the two neighbouring azimuths and linearly in range (``cv2.remap``,
    bilinear). Pixels beyond the last range bin are 0. With ``zero_min_range`` the first
    ``round(2.5 m / res)`` bins are zeroed (Boreas convention). Invalid azimuths count as 0.

    Returns:
        (P, P) float32 in [0, 1].
    """
    if cart_px < 1 or not cart_res_m > 0:
        raise DataError(f"polar_to_cartesian: need cart_px >= 1 and cart_res_m > 0 m, got "
                        f"{cart_px}, {cart_res_m}")
    num_az, num_bins = scan.power.shape
    bin_f, _, _, used_bins = _cartesian_geometry(num_bins, float(scan.range_res_m), int(cart_px),
                                                 float(cart_res_m), float(scan.range_offset_m))
    row_f, order = _azimuth_map(scan.encoder.tobytes(), int(cart_px), float(cart_res_m), num_bins,
                                float(scan.range_res_m))
    # Only the bins the image reaches are converted (a 640 px image at 0.2384 m/px needs ~54 %).
    power, valid = scan.power[:, :used_bins], scan.valid
    if order is not None:  # encoder not increasing through the sweep: sort rows by angle
        power, valid = power[order], valid[order]
    return _remap_polar(power, valid, float(scan.range_res_m), bin_f, row_f, zero_min_range)


def polar_to_cartesian_deskewed(scan: RadarScan, cart_px: int, cart_res_m: float,
                                velocity_mps: tuple[float, float], yaw_rate_radps: float,
                                ref_t_us: int | None = None,
                                zero_min_range: bool = True,
                                output_yaw_rad: float = 0.0) -> np.ndarray:
    """:func:`polar_to_cartesian` with every azimuth's returns moved to one reference time.

    Azimuth ``a`` is measured at its own stamp ``t_a`` (the sweep takes a whole revolution, 250 ms
    at 4 Hz). With the radar moving at constant planar velocity ``v`` and yaw rate ``ω`` (both in
    the radar frame at the reference time: x forward, y right, yaw about z down), the radar pose
    at ``t_a`` in the reference frame is ``T_ref_a = (R(ω dt), v dt)``, ``dt = t_a - t_ref``
    (first order in ``dt``). An output pixel at ``p`` (reference time) is read from the polar
    scan at ``p_a = R(-ω dt) (p - v dt)``; ``t_a`` is the stamp of ``p_a``'s azimuth, found by
    two fixed-point steps (the correction moves a point by a fraction of a degree).

    Args:
        scan: the polar scan (its ``azimuth_t_us`` give each azimuth's time).
        cart_px, cart_res_m: output image side [px] and resolution [m/px].
        velocity_mps: ``(v_x, v_y)`` [m/s] of the radar in its own frame.
        yaw_rate_radps: ``ω`` [rad/s] about the radar's z (down).
        ref_t_us: the reference time [µs]; None: the scan stamp ``scan.t_us``.
        zero_min_range: zero the first ``round(2.5 m / res)`` bins (Boreas convention).
        output_yaw_rad: the image drawn turned by this yaw, ``J(p) = I(R(yaw)^T p)`` as
            ``network.radar_correlation.rotate_image`` turns an image, but straight from the
            polar scan: one resampling, on the output grid only.
    Returns:
        (P, P) float32 in [0, 1]; with zero motion the same image as :func:`polar_to_cartesian`
        up to the interpolation of the azimuth (here linear in angle between the measured
        encoder counts as well).
    """
    if cart_px < 1 or not cart_res_m > 0:
        raise DataError(f"polar_to_cartesian_deskewed: need cart_px >= 1 and cart_res_m > 0 m, "
                        f"got {cart_px}, {cart_res_m}")
    num_az, num_bins = scan.power.shape
    t_ref = float(scan.t_us if ref_t_us is None else ref_t_us)
    encoder = scan.encoder.astype(np.int64)
    rel = np.mod(encoder - encoder[0], RADAR_ENCODER_SIZE)  # counts swept since row 0
    order = np.argsort(rel, kind="stable")
    knots = np.append(rel[order], RADAR_ENCODER_SIZE).astype(np.float64)
    rows = np.arange(num_az + 1, dtype=np.float64)
    stamps = scan.azimuth_t_us[order].astype(np.float64)
    # the wrap row (row A = row 0 turned once more) sits one mean azimuth period after the last
    period_us = (stamps[-1] - stamps[0]) / max(num_az - 1, 1)
    stamps = np.append(stamps, stamps[-1] + period_us)

    centre = cart_px / 2.0 - 0.5
    idx = np.arange(cart_px, dtype=np.float64)
    x_out = np.broadcast_to((centre - idx)[:, None] * cart_res_m, (cart_px, cart_px))
    y_out = np.broadcast_to((idx - centre)[None, :] * cart_res_m, (cart_px, cart_px))
    co, so = math.cos(output_yaw_rad), math.sin(output_yaw_rad)
    x_ref, y_ref = co * x_out + so * y_out, -so * x_out + co * y_out  # R(yaw)^T p
    vx, vy, w = float(velocity_mps[0]), float(velocity_mps[1]), float(yaw_rate_radps)

    def row_of(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        counts = np.mod(np.arctan2(y, x), _TWO_PI) * (RADAR_ENCODER_SIZE / _TWO_PI)
        return np.interp(np.mod(counts - encoder[0], RADAR_ENCODER_SIZE), knots, rows)

    x_a, y_a = x_ref, y_ref
    for _ in range(2):
        dt_s = (np.interp(row_of(x_a, y_a), rows, stamps) - t_ref) * 1e-6
        c, s = np.cos(w * dt_s), np.sin(w * dt_s)
        dx, dy = x_ref - vx * dt_s, y_ref - vy * dt_s
        x_a, y_a = c * dx + s * dy, -s * dx + c * dy  # R(-ω dt) (p - v dt)
    row_f = row_of(x_a, y_a).astype(np.float32)
    bin_f = ((np.hypot(x_a, y_a) - float(scan.range_offset_m)) / float(scan.range_res_m)).astype(np.float32)
    bin_f[bin_f > num_bins - 1] = -1.0
    used_bins = min(num_bins, int(np.ceil(float(bin_f.max()))) + 2)
    power, valid = scan.power[order, :used_bins], scan.valid[order]
    return _remap_polar(power, valid, float(scan.range_res_m), bin_f, row_f, zero_min_range)
