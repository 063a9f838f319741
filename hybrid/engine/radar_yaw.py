"""The radar's own yaw for a frame with an IMU gap: the rotation without a gyro.

A front end whose rotation is the integrated gyro's (``measures["rotation_measured"]`` False:
the shipped RaCI-Net, the correlation prior) has no rotation of its own where the IMU stream
has a gap: the gyro it integrates is the interpolation across the gap, and the graph's IMU
factor is replaced by a bridge of velocity and bias. Nothing would measure the heading there.
The scans still do: :class:`GyroFreeYaw` measures the frame's yaw from the two scans alone,
with no gyro anywhere in the chain:

1. the yaw from the two cartesian images, started from zero
   (:func:`network.radar_rotation.radar_yaw`, ``PASSES_FROM_ZERO`` passes: each pass leaves a
   third or less of the residual, so the start at zero reaches the result as ``L^6 < 1 %``);
2. the translation at that yaw (:func:`network.radar_correlation.correlation_translation`);
3. both polar scans again as cartesian images with every azimuth moved to the scan's time at
   that motion (:func:`hybrid.data.radar.polar_to_cartesian_deskewed`), and the yaw once more
   from there: the sweep's motion distortion biases the raw yaw by -0.03 to -0.06 deg per frame
   (``network/radar_rotation.py``), which over a gap of 40 frames would be a degree or two of
   heading. Pushed cartesian images (no azimuth stamps) stop at step 1.

The front end then runs on a gap-filled IMU (:func:`gap_filled_imu`: the gyro a constant rate
about the radar's z that integrates to the radar's yaw over the frame, the accelerometer as
interpolated), so that what it builds on the rotation (the network's translation prior, the
correlation at the frame's yaw) sees the radar's rotation instead of the interpolated gyro's.
Its output's rotation is set to the radar's yaw with that yaw's sigma (:func:`with_radar_yaw`),
and the graph takes the frame's rotation as measured (``RelativePoseMeasurement.
rotation_measured``): the between factor carries the heading across the gap.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch

from hybrid.data.imu import ImuData, slice_imu
from hybrid.engine.front_end import FrontEndOutput, frame_dt_s, pose_frame_output
from hybrid.geometry import inverse, rot_z, vec_to_pose
from network.radar_correlation import MIN_RANGE_M, correlation_translation
from network.radar_rotation import YAW_PASSES, radar_yaw

PASSES_FROM_ZERO = 6  # without a gyro the first pass is pulled by up to 0.45 of the whole yaw
YAW_IMAGE_SCALE = 2  # polar scans read at this many times the network's pixels, same extent
# Roll and pitch of a frame whose rotation is the radar's yaw: the radar sees its plane only; a
# car's tilt changes by far less than this between two scans. Kept small because the radar's
# mounting lever arm turns a rotation's variance into translation variance of the body.
GAP_TILT_SIGMA_RAD = 0.05


class GyroFreeYaw:
    """The yaw ``T_r_r1`` [rad] of a frame from its two radar scans, and its sigma [rad].

    Polar scans are read at ``YAW_IMAGE_SCALE`` times the network's pixels over the same
    extent: at 512 px x 0.25 m the per-frame error is half that at 256 px x 0.5 m (on the
    default drive's straight, 0.034 deg against 0.075 deg; ``network/radar_rotation.py``),
    and over a gap it is the heading's random walk. Pushed cartesian images are read as they
    are.

    Args:
        px, res_m: the network's cartesian images [px, m/px] (``data.radar_cart_px``,
            ``data.radar_cart_res_m``); the ring used runs to half their side.
        max_shift_m: the largest translation the correlation searches [m].
    """

    def __init__(self, px: int, res_m: float, max_shift_m: float) -> None:
        self.cart_res_m = float(res_m)
        self.px, self.res_m = YAW_IMAGE_SCALE * int(px), float(res_m) / YAW_IMAGE_SCALE
        self.max_range_m = 0.5 * int(px) * float(res_m)
        self.max_shift_m = float(max_shift_m)

    def measure(self, scan0: Any, scan1: Any, dt_s: float) -> tuple[float, float]:
        """``(yaw, sigma)`` [rad] of the frame from ``scan0`` to ``scan1`` (polar
        ``RadarScan``, or cartesian images at the network's size) ``dt_s`` [s] apart."""
        yaw, sigma, _ = self.measure_motion(scan0, scan1, dt_s, translate=False)
        return yaw, sigma

    def measure_motion(self, scan0: Any, scan1: Any, dt_s: float, translate: bool = True,
                       max_shift_m: float | None = None) -> tuple[float, float, np.ndarray | None]:
        """``(yaw, sigma, t_xy)``: the yaw and its sigma [rad] as :meth:`measure`, and with
        ``translate`` the correlation's translation ``t_xy`` [m] (radar frame) of the two
        polar scans' deskewed images at the final yaw (None otherwise, and for cartesian
        images). ``max_shift_m``: this pair's search [m] (default: the constructor's)."""
        from hybrid.data.radar import RadarScan, polar_to_cartesian, polar_to_cartesian_deskewed

        shift = self.max_shift_m if max_shift_m is None else float(max_shift_m)
        polar = isinstance(scan0, RadarScan) and isinstance(scan1, RadarScan)
        res_m = self.res_m if polar else self.cart_res_m
        a, b = (torch.from_numpy(np.ascontiguousarray(
            polar_to_cartesian(s, self.px, res_m) if polar else s, dtype=np.float32)) for s in (scan0, scan1))
        zero = torch.zeros((), dtype=torch.float32)
        fit = radar_yaw(a, b, zero, res_m, self.max_range_m, passes=PASSES_FROM_ZERO)
        if not polar:
            return float(fit.yaw), float(fit.sigma), None
        yaw0 = float(fit.yaw)
        t = correlation_translation(a, b, fit.yaw, res_m, MIN_RANGE_M, self.max_range_m,
                                    shift).translation.double().numpy()
        v = (float(t[0]) / dt_s, float(t[1]) / dt_s)
        da, db = (torch.from_numpy(polar_to_cartesian_deskewed(s, self.px, res_m, v, yaw0 / dt_s))
                  for s in (scan0, scan1))
        fit = radar_yaw(da, db, fit.yaw, res_m, self.max_range_m, passes=YAW_PASSES)
        t_xy = None
        if translate:  # the deskewed images' shift at the final yaw: both scans at their stamps
            t_xy = correlation_translation(da, db, fit.yaw, res_m, MIN_RANGE_M, self.max_range_m,
                                           shift).translation.double().numpy()
        return float(fit.yaw), float(fit.sigma), t_xy


def gap_filled_imu(imu: ImuData, t0_us: int, t1_us: int, yaw_rad: float, R_b_r: np.ndarray) -> ImuData:
    """The IMU of ``[t0, t1]`` with its gyro replaced by the constant rate about the radar's z
    that turns the radar by ``yaw_rad`` over the frame (``R_b_r``: the radar's axes in the body
    frame); the accelerometer's samples and interpolated ends stay as they are."""
    part = slice_imu(imu, t0_us, t1_us)
    rate = float(yaw_rad) / ((t1_us - t0_us) * 1e-6)
    omega = np.broadcast_to(np.asarray(R_b_r, float)[:3, 2] * rate, part.omega.shape).copy()
    return ImuData(part.t_us, omega, part.acc, part.frame, part.gravity_included)


def with_radar_yaw(output: FrontEndOutput, yaw_rad: float, sigma_rad: float, T_b_r: np.ndarray,
                   T_b_pose: np.ndarray) -> FrontEndOutput:
    """``output`` with the rotation of its radar-frame pose set to ``Rz(yaw_rad)`` (the front
    end's translation kept) and its covariance's rotation block ``diag(GAP_TILT_SIGMA_RAD^2,
    GAP_TILT_SIGMA_RAD^2, sigma_rad^2)``, uncorrelated with the translation (the roll and pitch
    axes of a pose frame whose z is the radar's, up or down, see the same)."""
    pose, cov, cam_ok, masks = output
    T_p_r = inverse(T_b_pose) @ T_b_r
    T_r_r1 = inverse(T_p_r) @ vec_to_pose(np.asarray(pose, float)) @ T_p_r
    T_r_r1[:3, :3] = rot_z(float(yaw_rad))
    out_cov = np.array(cov, dtype=float)
    out_cov[3:, :] = 0.0
    out_cov[:, 3:] = 0.0
    out_cov[3:, 3:] = np.diag([GAP_TILT_SIGMA_RAD**2, GAP_TILT_SIGMA_RAD**2, float(sigma_rad) ** 2])
    out_pose, out_cov = pose_frame_output(T_r_r1, out_cov, T_b_r, T_b_pose)
    return out_pose, out_cov, cam_ok, masks


def run_with_radar_yaw(front_end: Any, yaw: GyroFreeYaw, iv: Any, imu: ImuData,
                       cameras: tuple[Any, Any], T_b_r: np.ndarray, T_b_pose: np.ndarray) -> FrontEndOutput:
    """``front_end`` on frame ``iv`` (an IMU gap inside) with the radar's own yaw: measured from
    the pushed scans, fed to the front end as a gap-filled gyro, set as the output's rotation."""
    yaw_rad, sigma_rad = yaw.measure(iv.scan0, iv.scan1, frame_dt_s(iv))
    filled = gap_filled_imu(imu, iv.t0_us, iv.t1_us, yaw_rad, T_b_r[:3, :3])
    output = front_end.run(iv, filled, cameras)
    return with_radar_yaw(output, yaw_rad, sigma_rad, T_b_r, T_b_pose)
