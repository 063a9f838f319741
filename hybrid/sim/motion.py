"""Smooth vehicle motion for the simulator: poses, velocities, angular rates and specific force.

A :class:`Motion` is a C2 curve in SE(3) of the Applanix (body ``b``: x right, y forward, z up)
frame in ENU. Position is a cubic B-spline per ENU axis; orientation is a cubic B-spline of three
continuous (unwrapped) angles ``a, b, c`` with

    R_enu_b = Rz(c) @ Ry(b) @ Rx(a)        (a about body x = right, b about forward, c heading)

Every derived quantity (velocity, acceleration, body angular rate and its derivative, specific
force) is an analytic derivative of the *same* splines, so poses and IMU samples are exactly
consistent (integrating ``omega_b`` and ``specific_force_b`` reproduces ``pose``).

Spline time is float seconds since ``t_ref_us``; public methods take int64 microseconds.
Two constructors: :meth:`Motion.from_boreas_demo` (real Boreas trajectories, smoothed) and
:meth:`Motion.procedural` (seeded synthetic drives: straights, turns, roundabouts, stops, hills).
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline, make_smoothing_spline
from scipy.ndimage import gaussian_filter1d

from hybrid.constants import GRAVITY_MPS2, SIM_MAX_PROCEDURAL_LENGTH_M
from hybrid.errors import SimulationError
from hybrid.geometry import euler_to_rot, make_pose, rot_to_euler

# Procedural drives start at this fixed epoch (2020-09-13 12:26:40 UTC) so that no wall clock
# enters a simulated sequence.
PROCEDURAL_EPOCH_US = 1_600_000_000_000_000
# ENU origin of procedural drives [m] (UTM-like magnitudes, as in Boreas).
PROCEDURAL_ORIGIN_ENU_M = (620000.0, 4850000.0, 150.0)
# Extra spline time fitted on each side of a real trajectory piece, so that radar azimuths and
# camera exposures at the piece's ends are evaluated away from the spline boundary [s].
_FIT_MARGIN_S = 6.0
# Sampling rate of procedural drives before the spline fit [Hz].
_PROCEDURAL_HZ = 20.0
_G_ENU = np.array([0.0, 0.0, -GRAVITY_MPS2])  # gravity vector in ENU (z up) [m/s^2]


def _rates_from_euler(ang: np.ndarray, d1: np.ndarray, d2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body angular rate and its derivative from the angles of ``Rz(c) Ry(b) Rx(a)``.

    Args:
        ang, d1, d2: (N, 3) angles ``[a, b, c]`` [rad], first and second time derivatives.
    Returns:
        ``omega_b`` (N, 3) [rad/s] and ``alpha_b = d omega_b / dt`` (N, 3) [rad/s^2].
    """
    a, b = ang[:, 0], ang[:, 1]
    da, db, dc = d1[:, 0], d1[:, 1], d1[:, 2]
    dda, ddb, ddc = d2[:, 0], d2[:, 1], d2[:, 2]
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    # omega_b = [da, 0, 0] + Rx(a)^T [0, db, 0] + Rx(a)^T Ry(b)^T [0, 0, dc]
    omega = np.stack([da - sb * dc, ca * db + sa * cb * dc, -sa * db + ca * cb * dc], axis=1)
    alpha = np.stack([
        dda - cb * db * dc - sb * ddc,
        -sa * da * db + ca * ddb + ca * da * cb * dc - sa * sb * db * dc + sa * cb * ddc,
        -ca * da * db - sa * ddb - sa * da * cb * dc - ca * sb * db * dc + ca * cb * ddc,
    ], axis=1)
    return omega, alpha


@dataclass(frozen=True, eq=False)
class Motion:
    """A smooth trajectory of the Applanix frame, valid for stamps in ``[t_fit0_us, t_fit1_us]``.

    ``t0_us``/``t1_us`` bound the piece that sensors should cover (the fitted span is wider, so
    a radar sweep or an exposure at the ends is still inside it).
    """

    t0_us: int
    t1_us: int
    t_ref_us: int
    t_fit0_us: int
    t_fit1_us: int
    pos_spline: BSpline  # seconds since t_ref -> (3,) position in ENU minus origin_enu_m [m]
    ang_spline: BSpline  # seconds since t_ref -> (3,) angles [a, b, c] [rad]
    origin_enu_m: tuple[float, float, float]
    source: str  # e.g. "boreas-demo:boreas-2021-08-05-13-34:500:1000" or "procedural:1000"

    # --- evaluation -----------------------------------------------------------------------------

    def _s(self, t_us: np.ndarray) -> np.ndarray:
        t_us = np.asarray(t_us, dtype=np.int64)
        if t_us.ndim != 1:
            raise SimulationError(f"motion: expected stamps of shape (N,), got {t_us.shape}")
        if t_us.size and (t_us.min() < self.t_fit0_us or t_us.max() > self.t_fit1_us):
            raise SimulationError(
                f"motion {self.source}: stamps [{t_us.min()}, {t_us.max()}] us outside the "
                f"simulated span [{self.t_fit0_us}, {self.t_fit1_us}] us")
        return (t_us - self.t_ref_us).astype(np.float64) * 1e-6

    def pose(self, t_us: np.ndarray) -> np.ndarray:
        """``T_enu_applanix`` (N, 4, 4) at stamps ``t_us`` (N,) int64 [us]."""
        s = self._s(t_us)
        p = self.pos_spline(s) + np.asarray(self.origin_enu_m)
        return make_pose(euler_to_rot(self.ang_spline(s)), p)

    def rotation(self, t_us: np.ndarray) -> np.ndarray:
        """``R_enu_applanix`` (N, 3, 3)."""
        return euler_to_rot(self.ang_spline(self._s(t_us)))

    def velocity_enu(self, t_us: np.ndarray) -> np.ndarray:
        """Velocity of the Applanix origin in ENU (N, 3) [m/s]."""
        return self.pos_spline(self._s(t_us), 1)

    def acceleration_enu(self, t_us: np.ndarray) -> np.ndarray:
        """Acceleration of the Applanix origin in ENU (N, 3) [m/s^2] (gravity not included)."""
        return self.pos_spline(self._s(t_us), 2)

    def _omega_alpha(self, t_us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = self._s(t_us)
        return _rates_from_euler(self.ang_spline(s), self.ang_spline(s, 1), self.ang_spline(s, 2))

    def omega_b(self, t_us: np.ndarray) -> np.ndarray:
        """Body (Applanix-frame) angular rate (N, 3) [rad/s]."""
        return self._omega_alpha(t_us)[0]

    def angular_acceleration_b(self, t_us: np.ndarray) -> np.ndarray:
        """Derivative of :meth:`omega_b` (N, 3) [rad/s^2] (same in body and ENU-rotated sense)."""
        return self._omega_alpha(t_us)[1]

    def specific_force_b(self, t_us: np.ndarray, lever_arm_b_m: np.ndarray | None = None) -> np.ndarray:
        """Specific force (what an accelerometer reads) in the Applanix frame (N, 3) [m/s^2].

        ``f_b = R_enu_b^T (a_enu - g_enu)`` with ``g_enu = (0, 0, -GRAVITY_MPS2)``: a level
        vehicle at rest reads ``+g`` on z. With ``lever_arm_b_m`` (3,), the force at the point
        ``p + R r`` rigidly attached to the body: ``+ alpha x r + omega x (omega x r)``.
        """
        R = self.rotation(t_us)
        f_b = np.einsum("nji,nj->ni", R, self.acceleration_enu(t_us) - _G_ENU)
        if lever_arm_b_m is not None:
            r = np.asarray(lever_arm_b_m, dtype=float).reshape(3)
            if np.any(r != 0.0):
                w, al = self._omega_alpha(t_us)
                f_b = f_b + np.cross(al, r) + np.cross(w, np.cross(w, r))
        return f_b

    # --- bookkeeping ----------------------------------------------------------------------------

    @property
    def duration_s(self) -> float:
        return (self.t1_us - self.t0_us) * 1e-6

    def length_m(self, rate_hz: float = 20.0) -> float:
        """Path length of the piece ``[t0_us, t1_us]`` [m] (summed at ``rate_hz``)."""
        t = self.stamps(rate_hz)
        return float(np.sum(np.linalg.norm(np.diff(self.pose(t)[:, :3, 3], axis=0), axis=1)))

    def stamps(self, rate_hz: float, t_start_us: int | None = None, t_end_us: int | None = None) -> np.ndarray:
        """Regular stamps (int64 [us]) at ``rate_hz`` from ``t_start_us`` (default ``t0_us``) to
        ``t_end_us`` (default ``t1_us``), inclusive where they fall on the grid."""
        start = self.t0_us if t_start_us is None else int(t_start_us)
        end = self.t1_us if t_end_us is None else int(t_end_us)
        step_us = 1e6 / rate_hz
        n = int(np.floor((end - start) / step_us + 1e-9)) + 1
        return start + np.round(np.arange(n) * step_us).astype(np.int64)

    # --- constructors ---------------------------------------------------------------------------

    @classmethod
    def from_samples(cls, t_us: np.ndarray, T_enu_applanix: np.ndarray, t0_us: int, t1_us: int,
                     source: str, smooth: bool = True) -> "Motion":
        """Fit splines through sampled poses (N,) int64 [us], (N, 4, 4).

        ``smooth=True`` uses cubic smoothing splines (generalised cross-validation picks the
        smoothing per axis) for measured trajectories; ``smooth=False`` interpolates (C2 cubic).
        """
        t_us = np.asarray(t_us, dtype=np.int64)
        T = np.asarray(T_enu_applanix, dtype=float)
        if t_us.ndim != 1 or T.shape != (len(t_us), 4, 4):
            raise SimulationError(f"motion samples: expected (N,) stamps and (N, 4, 4) poses, "
                                  f"got {t_us.shape} and {T.shape}")
        if len(t_us) < 8 or np.any(np.diff(t_us) <= 0):
            raise SimulationError(f"motion {source}: need >= 8 strictly increasing stamps, got "
                                  f"{len(t_us)}")
        t_ref = int(t_us[0])
        s = (t_us - t_ref).astype(np.float64) * 1e-6
        origin = tuple(float(v) for v in np.round(T[0, :3, 3]))
        pos = T[:, :3, 3] - np.asarray(origin)
        ang = rot_to_euler(T[:, :3, :3])
        ang = np.unwrap(ang, axis=0)  # continuous heading (and roll/pitch) across +-pi
        if smooth:
            pos_spl = _stack_splines([make_smoothing_spline(s, pos[:, i]) for i in range(3)])
            ang_spl = _stack_splines([make_smoothing_spline(s, ang[:, i]) for i in range(3)])
        else:
            pos_spl = make_interp_spline(s, pos, k=3, bc_type="natural")
            ang_spl = make_interp_spline(s, ang, k=3, bc_type="natural")
        return cls(t0_us=int(t0_us), t1_us=int(t1_us), t_ref_us=t_ref, t_fit0_us=int(t_us[0]),
                   t_fit1_us=int(t_us[-1]), pos_spline=pos_spl, ang_spline=ang_spl,
                   origin_enu_m=origin, source=source)

    @classmethod
    def from_boreas_demo(cls, seq_name: str, start_m: float, length_m: float,
                         demo_root: str | Path | None = None) -> "Motion":
        """A piece of a real Boreas drive: ``length_m`` of path starting ``start_m`` into it.

        Reads ``<demo_root>/gt/<seq>/applanix/lidar_poses.csv`` (or ``radar_poses.csv``) and
        maps it to the Applanix frame with ``calib/T_applanix_lidar.txt`` (and, for radar poses,
        ``T_radar_lidar``). ``demo_root=None`` reads the copy shipped in ``hybrid/assets``.
        """
        from hybrid.sim.calibration import demo_applanix_poses

        if length_m <= 0 or start_m < 0:
            raise SimulationError(f"boreas-demo:{seq_name}: need start_m >= 0 and length_m > 0 "
                                  f"[m], got {start_m}, {length_m}")
        t_us, T = demo_applanix_poses(seq_name, demo_root)
        dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1))])
        if start_m + length_m > dist[-1]:
            raise SimulationError(
                f"boreas-demo:{seq_name}: piece {start_m:.0f}+{length_m:.0f} m exceeds the drive's "
                f"{dist[-1]:.0f} m")
        t0 = int(np.round(np.interp(start_m, dist, t_us.astype(float))))
        t1 = int(np.round(np.interp(start_m + length_m, dist, t_us.astype(float))))
        margin_us = int(_FIT_MARGIN_S * 1e6)
        keep = (t_us >= t0 - margin_us) & (t_us <= t1 + margin_us)
        t0 = max(t0, int(t_us[keep][0]) + margin_us // 6)
        t1 = min(t1, int(t_us[keep][-1]) - margin_us // 6)
        src = f"boreas-demo:{seq_name}:{start_m:g}:{length_m:g}"
        return cls.from_samples(t_us[keep], T[keep], t0, t1, src, smooth=True)

    @classmethod
    def procedural(cls, seed: int, length_m: float = 1000.0, cruise_mps: float = 11.0,
                   max_lat_acc_mps2: float = 2.5) -> "Motion":
        """A seeded synthetic drive of ``length_m`` [m]: straights, turns, roundabouts, stops, hills.

        The route is planned as curvature ``kappa(s)`` and grade ``g(s)`` along arc length
        (smoothed, clothoid-like transitions), the speed follows the cruise speed limited by the
        lateral acceleration ``v <= sqrt(a_lat / |kappa|)`` and comes to rest at stops, then the
        sampled poses are interpolated by C2 splines.
        """
        if length_m < 10.0:
            raise SimulationError(f"procedural: length_m must be >= 10 m, got {length_m}")
        if not length_m <= SIM_MAX_PROCEDURAL_LENGTH_M:  # also rejects nan
            raise SimulationError(f"procedural: length_m must be <= {SIM_MAX_PROCEDURAL_LENGTH_M:g} m, "
                                  f"got {length_m}")
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(b"motion")]))
        ds = 0.5  # planning resolution along the path [m]
        kappa, grade, vmax, stops = _plan_route(rng, length_m + 60.0, ds, cruise_mps)
        # Clothoid-like transitions: smooth curvature, grade and the speed limit along s.
        kappa = gaussian_filter1d(kappa, 4.0 / ds, mode="nearest")
        grade = gaussian_filter1d(grade, 10.0 / ds, mode="nearest")
        vmax = np.minimum(vmax, np.sqrt(max_lat_acc_mps2 / np.maximum(np.abs(kappa), 1e-6)))
        vmax = gaussian_filter1d(vmax, 8.0 / ds, mode="nearest")
        s_grid = np.arange(len(kappa)) * ds
        heading = rng.uniform(-np.pi, np.pi) + np.concatenate([[0.0], np.cumsum(kappa[:-1] * ds)])
        t_arr, s_arr = _drive(s_grid, vmax, stops, length_m)
        T = _poses_along(t_arr, s_arr, s_grid, heading, grade, kappa)
        t_us = PROCEDURAL_EPOCH_US + np.round(t_arr * 1e6).astype(np.int64)
        t_end = float(np.interp(length_m, s_arr, t_arr))
        t0 = int(t_us[0] + 1_000_000)  # keep 1 s of fitted motion before the piece
        t1 = int(PROCEDURAL_EPOCH_US + round(t_end * 1e6))
        return cls.from_samples(t_us, T, t0, min(t1, int(t_us[-1]) - 1_000_000),
                                f"procedural:{length_m:g}", smooth=False)


def _plan_route(rng: np.random.Generator, total: float, ds: float, cruise_mps: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[float, float]]]:
    """The route's curvature ``kappa`` [1/m, + = left turn], grade ``dz/ds`` and speed limit
    [m/s] every ``ds`` metres of ``total``, unsmoothed, and its stops ``(s [m], wait [s])``:
    a random sequence of straights, turns, roundabouts, stops and hills."""
    n = int(np.ceil(total / ds)) + 1
    kappa = np.zeros(n)  # curvature [1/m], + = left turn
    grade = np.zeros(n)  # dz/ds
    vmax = np.full(n, cruise_mps)
    stops: list[tuple[float, float]] = []  # (s [m], wait [s])
    s_cur = 30.0  # leave the start straight
    kinds = ("straight", "turn", "roundabout", "stop", "hill")
    while s_cur < total:
        kind = kinds[int(rng.choice(5, p=[0.3, 0.3, 0.12, 0.13, 0.15]))]
        i0 = int(s_cur / ds)
        if kind == "straight":
            seg = rng.uniform(40.0, 150.0)
            vmax[i0:int((s_cur + seg) / ds)] = rng.uniform(0.8, 1.25) * cruise_mps
        elif kind == "turn":
            radius = rng.uniform(12.0, 40.0)
            angle = rng.uniform(np.pi / 6, np.pi / 2) * rng.choice([-1.0, 1.0])
            seg = radius * abs(angle)
            kappa[i0:int((s_cur + seg) / ds)] = np.sign(angle) / radius
        elif kind == "roundabout":
            # Right-hand traffic: veer right on entry, go anticlockwise, veer right to exit.
            radius = rng.uniform(12.0, 20.0)
            around = rng.choice([np.pi / 2, np.pi, 1.5 * np.pi])
            entry = radius * (np.pi / 4)
            ring = radius * (around + np.pi / 2)
            i1, i2 = int((s_cur + entry) / ds), int((s_cur + entry + ring) / ds)
            i3 = int((s_cur + 2 * entry + ring) / ds)
            kappa[i0:i1] = -1.0 / (2 * radius)
            kappa[i1:i2] = 1.0 / radius
            kappa[i2:i3] = -1.0 / (2 * radius)
            seg = 2 * entry + ring
        elif kind == "stop":
            seg = 25.0
            stops.append((s_cur + seg / 2, rng.uniform(1.5, 5.0)))
        else:  # hill: a smooth bump in grade
            seg = rng.uniform(80.0, 200.0)
            g = rng.uniform(0.02, 0.07) * rng.choice([-1.0, 1.0])
            i1 = int((s_cur + seg) / ds)
            bump = g * np.sin(np.linspace(0.0, 2 * np.pi, max(i1 - i0, 1)))
            grade[i0:i1] += bump[: len(grade[i0:i1])]
        s_cur += seg + rng.uniform(10.0, 40.0)
    return kappa, grade, vmax, stops


def _drive(s_grid: np.ndarray, vmax: np.ndarray, stops: list[tuple[float, float]], length_m: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """Time ``t [s]`` and arc length ``s [m]`` at ``_PROCEDURAL_HZ``: accelerate and brake within
    comfortable limits towards the speed limit, halt at each stop for its wait (start at rest
    for 2 s); ``s`` then smoothed (jerk-limited) and kept non-decreasing."""
    dt = 1.0 / _PROCEDURAL_HZ
    a_acc, a_brk = 1.5, 2.5  # comfortable accel / braking [m/s^2]
    t_list, s_list, v = [0.0], [0.0], 0.0
    s_pos, t, stop_i, wait_left = 0.0, 0.0, 0, 2.0  # start at rest for 2 s
    while s_pos < length_m + 20.0:
        if wait_left > 0:
            wait_left -= dt
            v = 0.0
        else:
            target = float(np.interp(s_pos, s_grid, vmax))
            if stop_i < len(stops):
                d_stop = stops[stop_i][0] - s_pos
                if d_stop <= 0.05:
                    wait_left, stop_i, v = stops[stop_i][1], stop_i + 1, 0.0
                else:
                    target = min(target, np.sqrt(2 * 0.8 * a_brk * max(d_stop - 0.05, 0.0)))
            v = v + np.clip(target - v, -a_brk * dt, a_acc * dt)
            s_pos += v * dt
        t += dt
        t_list.append(t)
        s_list.append(s_pos)
    t_arr = np.asarray(t_list)
    s_arr = gaussian_filter1d(np.asarray(s_list), 0.3 / dt, mode="nearest")  # jerk-limited
    return t_arr, np.maximum.accumulate(s_arr)


def _poses_along(t_arr: np.ndarray, s_arr: np.ndarray, s_grid: np.ndarray, heading: np.ndarray,
                 grade: np.ndarray, kappa: np.ndarray) -> np.ndarray:
    """Applanix poses ``T_enu_applanix`` (N, 4, 4) at the time samples of the drive."""
    hd = np.interp(s_arr, s_grid, heading)
    g_t = np.interp(s_arr, s_grid, grade)
    # Integrate the path at the time samples (midpoint rule on each step's arc length), so
    # the position is as smooth as the heading and grade profiles.
    d_s = np.diff(s_arr)
    h_mid = 0.5 * (hd[1:] + hd[:-1])
    steps = np.stack([np.cos(h_mid) * d_s, np.sin(h_mid) * d_s, 0.5 * (g_t[1:] + g_t[:-1]) * d_s], 1)
    xyz = np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    k_t = np.interp(s_arr, s_grid, kappa)
    v_t = np.gradient(s_arr, t_arr)
    # Body attitude: nose up with the grade (about x right), lean out of turns (about y
    # forward, ~0.4 deg per m/s^2 of lateral acceleration), forward axis along the heading.
    ang = np.stack([np.arctan(g_t), np.deg2rad(0.4) * v_t**2 * k_t, hd - np.pi / 2], axis=1)
    return make_pose(euler_to_rot(ang), xyz + np.asarray(PROCEDURAL_ORIGIN_ENU_M))


def _stack_splines(splines: list[BSpline]) -> BSpline:
    """Combine per-axis cubic splines with identical knots into one vector-valued BSpline."""
    t = splines[0].t
    for sp in splines[1:]:
        if sp.t.shape != t.shape or not np.allclose(sp.t, t):
            raise SimulationError("motion: smoothing splines have different knots")
    return BSpline(t, np.stack([sp.c for sp in splines], axis=1), splines[0].k)


__all__ = ["Motion", "PROCEDURAL_EPOCH_US"]
