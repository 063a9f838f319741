"""Plain numpy records that go into and come out of the factor graph.

``graphs/`` knows poses, covariances and IMU samples as numpy arrays, nothing else (no torch, no
``hybrid``). Every record validates itself on construction and raises :class:`ValueError` with a
one-line message (what was expected, what was found, units); ``hybrid/`` wraps these into
:class:`hybrid.errors.GraphError`.

Frames: ``w`` is the smoother's world frame (ENU when GNSS is used), ``b`` the body frame
(Applanix: x right, y forward, z up). Pose covariances are 6x6 in GTSAM's Pose3 tangent order
``[rot(3) rad, trans(3) m]``, expressed in the body frame of the pose they belong to (right
perturbation ``T = T_hat @ Exp(xi)``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

_SYM_RTOL = 1e-6  # relative asymmetry tolerated in a covariance (float round-off of J P J^T)
_ROT_ATOL = 1e-6  # |R^T R - I| tolerated in a pose


def check_finite(name: str, a: np.ndarray) -> None:
    """Raise ValueError if ``a`` holds NaN or inf."""
    if not np.all(np.isfinite(a)):
        bad = int(np.size(a) - np.count_nonzero(np.isfinite(a)))
        raise ValueError(f"{name}: expected finite values, found {bad} NaN/inf entries")


def check_shape(name: str, a: np.ndarray, shape: tuple) -> None:
    """Raise ValueError unless ``a.shape == shape`` (``-1`` matches any size)."""
    ok = a.ndim == len(shape) and all(s == -1 or s == d for s, d in zip(shape, a.shape))
    if not ok:
        want = "(" + ", ".join("N" if s == -1 else str(s) for s in shape) + ")"
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")


def check_pose(name: str, T: np.ndarray) -> np.ndarray:
    """Validate a 4x4 rigid transform; returns it as float64."""
    T = np.asarray(T, dtype=float)
    check_shape(name, T, (4, 4))
    check_finite(name, T)
    R = T[:3, :3]
    err = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if err > _ROT_ATOL or np.linalg.det(R) <= 0.0 or np.any(T[3] != (0.0, 0.0, 0.0, 1.0)):
        raise ValueError(f"{name}: expected a rigid transform (orthonormal R, det +1, last row "
                         f"0 0 0 1), found |R^T R - I| = {err:.2e}, det = {np.linalg.det(R):.3f}")
    return T


def check_covariance(name: str, cov: np.ndarray, dim: int = 6) -> np.ndarray:
    """Validate a symmetric positive-definite ``(dim, dim)`` covariance; returns it symmetrised."""
    cov = np.asarray(cov, dtype=float)
    check_shape(name, cov, (dim, dim))
    check_finite(name, cov)
    scale = max(float(np.max(np.abs(cov))), 1e-300)
    asym = float(np.max(np.abs(cov - cov.T)))
    if asym > _SYM_RTOL * scale:
        raise ValueError(f"{name}: expected a symmetric covariance, found max |C - C^T| = {asym:.3e}")
    cov = 0.5 * (cov + cov.T)
    try:
        np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        eig = float(np.min(np.linalg.eigvalsh(cov)))
        raise ValueError(f"{name}: expected a positive-definite covariance, "
                         f"found smallest eigenvalue {eig:.3e}") from None
    return cov


def check_increasing(name: str, t_us: np.ndarray) -> None:
    """Raise ValueError unless the stamps are strictly increasing."""
    if t_us.size > 1:
        d = np.diff(t_us)
        if np.any(d <= 0):
            k = int(np.argmax(d <= 0))
            raise ValueError(f"{name}: expected strictly increasing stamps [us], found "
                             f"t[{k}] = {int(t_us[k])} followed by t[{k + 1}] = {int(t_us[k + 1])}")


def _as_stamps(name: str, t_us: np.ndarray) -> np.ndarray:
    t = np.asarray(t_us)
    if t.dtype.kind not in "iu":
        if not np.all(np.isfinite(t)) or np.any(t != np.round(t)):
            raise ValueError(f"{name}: expected integer microsecond stamps, got dtype {t.dtype}")
    return t.astype(np.int64)


@dataclass(frozen=True)
class RelativePoseMeasurement:
    """A relative pose between two states, in the body frame (e.g. one network output).

    Attributes:
        t0_us, t1_us: stamps [us] of the earlier and later state (t1 > t0).
        T_i_j: (4, 4) pose of body frame j in body frame i, ``inv(T_w_i) @ T_w_j``.
        cov_rot_trans: (6, 6) covariance of the error ``Log(T_i_j^-1 @ T_i_j_true)`` in GTSAM
            tangent order ``[rot rad, trans m]``, frame of body j.
        i, j: optional state indices; when ``None`` the smoother matches states by stamp.
        rotation_measured: False when the rotation is not the front end's own measurement (a
            network whose rotation is the integrated gyro's): with the IMU in the graph, the
            factor then constrains the translation only, and the gyro is counted once.
        planar: True for a planar sensor's measurement (a spinning radar sees x, y and yaw):
            with the IMU in the graph, its z, roll and pitch are left to the IMU
            (``graph.between_sigma_z_m``, ``graph.between_sigma_tilt_rad``).
    """

    t0_us: int
    t1_us: int
    T_i_j: np.ndarray
    cov_rot_trans: np.ndarray
    i: Optional[int] = None
    j: Optional[int] = None
    rotation_measured: bool = True
    planar: bool = False

    def __post_init__(self) -> None:
        if int(self.t1_us) <= int(self.t0_us):
            raise ValueError(f"relative pose: expected t1_us > t0_us, got t0_us={int(self.t0_us)}, "
                             f"t1_us={int(self.t1_us)}")
        if (self.i is None) != (self.j is None):
            raise ValueError(f"relative pose: give both state indices i and j or neither, "
                             f"got i={self.i}, j={self.j}")
        if self.i is not None and not 0 <= self.i < self.j:
            raise ValueError(f"relative pose: expected 0 <= i < j, got i={self.i}, j={self.j}")
        object.__setattr__(self, "T_i_j", check_pose("relative pose T_i_j", self.T_i_j))
        object.__setattr__(self, "cov_rot_trans",
                           check_covariance("relative pose cov_rot_trans", self.cov_rot_trans))


@dataclass(frozen=True)
class ImuSamples:
    """IMU samples in the body frame.

    Attributes:
        t_us: (N,) int64 strictly increasing stamps [us].
        acc_b: (N, 3) specific force [m/s^2] (gravity included or not: the caller sets
            ``gravity_mps2`` of the preintegration accordingly).
        omega_b: (N, 3) angular rate [rad/s].
    Sample k holds on ``[t_k, t_{k+1})`` (zero-order hold) during preintegration.
    """

    t_us: np.ndarray
    acc_b: np.ndarray
    omega_b: np.ndarray

    def __post_init__(self) -> None:
        t = _as_stamps("IMU t_us", self.t_us)
        check_shape("IMU t_us", t, (-1,))
        acc = np.asarray(self.acc_b, dtype=float)
        omega = np.asarray(self.omega_b, dtype=float)
        check_shape("IMU acc_b [m/s^2]", acc, (t.size, 3))
        check_shape("IMU omega_b [rad/s]", omega, (t.size, 3))
        if t.size < 1:
            raise ValueError("IMU samples: expected at least 1 sample, got 0")
        check_finite("IMU acc_b [m/s^2]", acc)
        check_finite("IMU omega_b [rad/s]", omega)
        check_increasing("IMU t_us", t)
        object.__setattr__(self, "t_us", t)
        object.__setattr__(self, "acc_b", acc)
        object.__setattr__(self, "omega_b", omega)

    def __len__(self) -> int:
        return int(self.t_us.size)

    def slice_us(self, t0_us: int, t1_us: int) -> "ImuSamples":
        """Samples needed to integrate ``[t0_us, t1_us]``: the last one at or before ``t0_us``
        through the first one at or after ``t1_us`` (new record)."""
        lo = max(int(np.searchsorted(self.t_us, t0_us, side="right")) - 1, 0)
        hi = min(int(np.searchsorted(self.t_us, t1_us, side="left")) + 1, self.t_us.size)
        return ImuSamples(self.t_us[lo:hi], self.acc_b[lo:hi], self.omega_b[lo:hi])


@dataclass(frozen=True)
class GnssFix:
    """One GNSS antenna position fix.

    Attributes:
        t_us: stamp [us].
        pos_enu: (3,) antenna position [m] in the world (ENU) frame.
        sigma_m: (3,) standard deviation [m] per ENU axis (> 0).
    """

    t_us: int
    pos_enu: np.ndarray
    sigma_m: np.ndarray

    def __post_init__(self) -> None:
        pos = np.asarray(self.pos_enu, dtype=float)
        sig = np.asarray(self.sigma_m, dtype=float)
        check_shape("GNSS pos_enu [m]", pos, (3,))
        check_shape("GNSS sigma_m [m]", sig, (3,))
        check_finite(f"GNSS fix at t={int(self.t_us)} us pos_enu [m]", pos)
        check_finite(f"GNSS fix at t={int(self.t_us)} us sigma_m [m]", sig)
        if np.any(sig <= 0):
            raise ValueError(f"GNSS fix at t={int(self.t_us)} us: expected sigma_m > 0 [m], got {sig}")
        object.__setattr__(self, "t_us", int(self.t_us))
        object.__setattr__(self, "pos_enu", pos)
        object.__setattr__(self, "sigma_m", sig)


@dataclass(frozen=True)
class StateEstimate:
    """Estimate of one state: what :meth:`IncrementalSmoother.add_state` returns.

    ``T_w_b`` (4, 4), ``vel_w`` (3,) [m/s] world frame, ``bias`` (6,) ``[acc m/s^2, gyro rad/s]``,
    ``cov_rot_trans`` (6, 6) marginal pose covariance ``[rot, trans]`` in the body frame.
    Velocity and bias are NaN when the smoother runs without IMU.
    """

    t_us: int
    T_w_b: np.ndarray
    vel_w: np.ndarray
    bias: np.ndarray
    cov_rot_trans: np.ndarray


@dataclass(frozen=True)
class SmootherResult:
    """The smoothed trajectory.

    Attributes:
        t_us: (N,) int64 state stamps [us].
        T_w_b: (N, 4, 4) body poses in the world frame.
        vel_w: (N, 3) velocity [m/s] in the world frame (NaN without IMU).
        bias: (N, 6) IMU bias ``[acc (3) m/s^2, gyro (3) rad/s]`` (NaN without IMU).
        cov_rot_trans: (N, 6, 6) marginal pose covariances ``[rot, trans]`` in each body frame.
        gnss_rejected: GNSS fixes the innovation gate kept out of the graph
            (:mod:`graphs.gnss_gate`).
    """

    t_us: np.ndarray
    T_w_b: np.ndarray
    vel_w: np.ndarray
    bias: np.ndarray
    cov_rot_trans: np.ndarray
    gnss_rejected: int = 0

    def __len__(self) -> int:
        return int(self.t_us.size)
