"""One small ``add_*`` function per factor type: building the graph stays separate from solving
and reporting it.

Keys: ``X(k)`` pose (Pose3, body in world), ``V(k)`` velocity (world frame, m/s), ``B(k)`` IMU
bias (``[acc, gyro]``), ``E(k)`` the correlated part of the error of the relative pose that
ends at state k (6-vector, ``[rot, trans]`` tangent, only with ``graph.learned_error_correlation``). Every function appends to ``graph`` (hence ``add_``) and returns nothing.
Noise models are built here from sigmas in physical units.
"""
from __future__ import annotations

from typing import Optional

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, E, V, X

from graphs.config import GraphConfig, RobustKernel
from graphs.types import check_covariance, check_finite, check_pose, check_shape


def _diagonal(name: str, sigmas: np.ndarray, dim: int) -> gtsam.noiseModel.Diagonal:
    sigmas = np.asarray(sigmas, dtype=float)
    check_shape(name, sigmas, (dim,))
    check_finite(name, sigmas)
    if np.any(sigmas <= 0):
        raise ValueError(f"{name}: expected sigmas > 0, got {sigmas}")
    return gtsam.noiseModel.Diagonal.Sigmas(sigmas)


def robust(model: gtsam.noiseModel.Base, kernel: RobustKernel, k: float) -> gtsam.noiseModel.Base:
    """Wrap ``model`` in the M-estimator ``kernel`` of width ``k`` (in sigmas); NONE returns it."""
    kernel = RobustKernel(kernel)
    if kernel is RobustKernel.NONE:
        return model
    if kernel is RobustKernel.HUBER:
        m_est = gtsam.noiseModel.mEstimator.Huber.Create(k)
    else:
        m_est = gtsam.noiseModel.mEstimator.Cauchy.Create(k)
    return gtsam.noiseModel.Robust.Create(m_est, model)


def pose_prior_sigmas(cfg: GraphConfig, use_imu: bool = True) -> np.ndarray:
    """(6,) prior sigmas ``[rot rad (3), trans m (3)]`` of the first pose.

    With the IMU, the rotations about the body's x and y axes (roll and pitch of the first state)
    get ``graph.prior_tilt_sigma_rad``: a start pose that is not surveyed (identity, a GNSS fix)
    says nothing about the vehicle's tilt, and holding it at the start pose's would put gravity
    in the wrong direction for the whole drive (a 1° error is 0.17 m/s^2 of phantom acceleration);
    the IMU observes the tilt through gravity. The heading and the position stay the gauge.
    """
    rot = np.full(3, cfg.prior_rot_sigma_rad)
    if use_imu and cfg.prior_tilt_sigma_rad is not None:
        rot[:2] = max(cfg.prior_tilt_sigma_rad, cfg.prior_rot_sigma_rad)
    return np.r_[rot, np.full(3, cfg.prior_pos_sigma_m)]


def bias_prior_sigmas(cfg: GraphConfig) -> np.ndarray:
    """(6,) prior sigmas ``[acc m/s^2 (3), gyro rad/s (3)]`` of the first bias."""
    return np.r_[np.full(3, cfg.prior_acc_bias_sigma_mps2), np.full(3, cfg.prior_gyro_bias_sigma_rps)]


# A rotation the front end did not measure (``RelativePoseMeasurement.rotation_measured``): 1 rad
# per frame carries no information next to the IMU factor's 1e-4 rad.
UNMEASURED_SIGMA_ROT_RAD = 1.0
# Tangent axes [rot x, rot y, rot z, trans x, trans y, trans z] of the body frame (Applanix:
# x right, y forward, z up): a planar sensor does not see roll/pitch (rot x, rot y) and z.
_TILT_AXES = (0, 1)
_Z_AXIS = 5


def decouple_axes(cov: np.ndarray, sigmas: dict[int, float]) -> np.ndarray:
    """``cov`` (6, 6) with each axis of ``sigmas`` uncorrelated from the others and of that sigma.

    The other axes keep their joint (marginal) covariance: the factor says exactly what it said
    about them, and only ``sigmas`` about the rest.
    """
    out = np.array(cov, dtype=float)
    for axis, sigma in sigmas.items():
        out[axis, :] = 0.0
        out[:, axis] = 0.0
        out[axis, axis] = sigma * sigma
    return out


def scaled_covariance(cov_rot_trans: np.ndarray, cfg: GraphConfig) -> np.ndarray:
    """A front end's (6, 6) ``[rot, trans]`` covariance with the configured scale and sigma floors."""
    floor = np.r_[np.full(3, cfg.learned_sigma_floor_rot_rad), np.full(3, cfg.learned_sigma_floor_trans_m)]
    return cfg.learned_cov_scale * np.asarray(cov_rot_trans, dtype=float) + np.diag(floor**2)


def learned_covariance(cov_rot_trans: np.ndarray, cfg: GraphConfig, use_imu: bool = True,
                       rotation_measured: bool = True, planar: bool = False) -> np.ndarray:
    """The (6, 6) ``[rot, trans]`` covariance a relative pose enters the graph with.

    :func:`scaled_covariance`; with the IMU in the graph, the axes a planar sensor does not see
    (``graph.between_sigma_z_m``, ``between_sigma_tilt_rad``) and, when the front end did not
    measure the rotation (it is the gyro's), all rotation axes are decoupled and loose, so that
    each piece of information is counted once.
    """
    cov = scaled_covariance(cov_rot_trans, cfg)
    if not use_imu:
        return cov
    loose: dict[int, float] = {}
    if planar and cfg.between_sigma_tilt_rad is not None:
        loose.update({a: cfg.between_sigma_tilt_rad for a in _TILT_AXES})
    if planar and cfg.between_sigma_z_m is not None:
        loose[_Z_AXIS] = cfg.between_sigma_z_m
    if not rotation_measured:
        loose.update({a: UNMEASURED_SIGMA_ROT_RAD for a in range(3)})
    return decouple_axes(cov, loose) if loose else cov


def add_pose_prior(graph: gtsam.NonlinearFactorGraph, k: int, T_w_b: np.ndarray,
                   sigmas_rot_trans: np.ndarray) -> None:
    """Prior on pose ``X(k)``: (4, 4) ``T_w_b``, sigmas (6,) ``[rot rad, trans m]`` (body frame)."""
    T_w_b = check_pose(f"pose prior X({k})", T_w_b)
    noise = _diagonal(f"pose prior X({k}) sigmas [rad, m]", sigmas_rot_trans, 6)
    graph.add(gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T_w_b), noise))


def add_velocity_prior(graph: gtsam.NonlinearFactorGraph, k: int, vel_w: np.ndarray,
                       sigma_mps: float) -> None:
    """Prior on velocity ``V(k)``: (3,) [m/s] in the world frame, isotropic ``sigma_mps``."""
    vel_w = np.asarray(vel_w, dtype=float)
    check_shape(f"velocity prior V({k}) [m/s]", vel_w, (3,))
    check_finite(f"velocity prior V({k}) [m/s]", vel_w)
    noise = _diagonal(f"velocity prior V({k}) sigma [m/s]", np.full(3, sigma_mps), 3)
    graph.add(gtsam.PriorFactorVector(V(k), vel_w, noise))


def add_bias_prior(graph: gtsam.NonlinearFactorGraph, k: int, bias: np.ndarray,
                   sigmas_acc_gyro: np.ndarray) -> None:
    """Prior on bias ``B(k)``: (6,) ``[acc m/s^2, gyro rad/s]`` with sigmas (6,) in the same units."""
    bias = np.asarray(bias, dtype=float)
    check_shape(f"bias prior B({k})", bias, (6,))
    check_finite(f"bias prior B({k})", bias)
    noise = _diagonal(f"bias prior B({k}) sigmas", sigmas_acc_gyro, 6)
    graph.add(gtsam.PriorFactorConstantBias(B(k), gtsam.imuBias.ConstantBias(bias[:3], bias[3:]), noise))


def add_between(graph: gtsam.NonlinearFactorGraph, i: int, j: int, T_i_j: np.ndarray,
                cov_rot_trans: np.ndarray, kernel: RobustKernel = RobustKernel.NONE,
                k: float = 1.345) -> None:
    """Relative pose ``X(i) -> X(j)``: (4, 4) ``T_i_j`` with a full (6, 6) ``[rot, trans]`` covariance.

    The error is ``Log(T_i_j^-1 @ X(i)^-1 @ X(j))``; ``kernel`` optionally robustifies it (the
    learned factors are the ones that can be outliers).
    """
    T_i_j = check_pose(f"between X({i})-X({j}) T_i_j", T_i_j)
    cov = check_covariance(f"between X({i})-X({j}) cov_rot_trans", cov_rot_trans)
    noise = robust(gtsam.noiseModel.Gaussian.Covariance(cov), kernel, k)
    graph.add(gtsam.BetweenFactorPose3(X(i), X(j), gtsam.Pose3(T_i_j), noise))


def add_between_correlated(graph: gtsam.NonlinearFactorGraph, i: int, j: int, T_i_j: np.ndarray,
                           cov_white: np.ndarray, kernel: RobustKernel = RobustKernel.NONE,
                           k: float = 1.345) -> None:
    """Relative pose ``X(i) -> X(j)`` whose error has a correlated part, the state ``E(j)``.

    Residual ``Log(T_i_j^-1 @ X(i)^-1 @ X(j)) - E(j) ~ N(0, cov_white)``: the between factor's
    error less its correlated part (:func:`add_error_chain` links the ``E``). The pose Jacobians
    are those of GTSAM's own ``BetweenFactorPose3``, read from its linearisation.
    """
    T_i_j = check_pose(f"between X({i})-X({j}) T_i_j", T_i_j)
    cov = check_covariance(f"between X({i})-X({j}) white cov_rot_trans", cov_white)
    plain = gtsam.BetweenFactorPose3(X(i), X(j), gtsam.Pose3(T_i_j), gtsam.noiseModel.Unit.Create(6))
    key_e = E(j)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: Optional[list]) -> np.ndarray:
        if H is None:  # error only (LM's trial steps): no Jacobians to build
            return plain.unwhitenedError(values) - values.atVector(key_e)
        A, b = plain.linearize(values).jacobian()  # unit noise: A = [dX(i) | dX(j)], b = -error
        H[0] = A[:, :6]
        H[1] = A[:, 6:]
        H[2] = -np.eye(6)
        return -b - values.atVector(key_e)

    noise = robust(gtsam.noiseModel.Gaussian.Covariance(cov), kernel, k)
    graph.add(gtsam.CustomFactor(noise, [X(i), X(j), key_e], error))


def add_error_prior(graph: gtsam.NonlinearFactorGraph, j: int, cov: np.ndarray) -> None:
    """Start of a chain of correlated errors: ``E(j) ~ N(0, cov)``."""
    cov = check_covariance(f"error prior E({j})", cov)
    graph.add(gtsam.PriorFactorVector(E(j), np.zeros(6), gtsam.noiseModel.Gaussian.Covariance(cov)))


def add_error_chain(graph: gtsam.NonlinearFactorGraph, i: int, j: int, phi: float,
                    cov_drive: np.ndarray) -> None:
    """First-order Gauss-Markov step ``E(j) - phi E(i) ~ N(0, cov_drive)``, ``0 <= phi < 1``.

    With ``cov_drive = (1 - phi^2) C`` the process keeps the stationary covariance ``C``.
    """
    phi = float(phi)
    if not 0.0 <= phi < 1.0:
        raise ValueError(f"error chain E({i})-E({j}): expected 0 <= phi < 1, got {phi}")
    cov = check_covariance(f"error chain E({i})-E({j}) drive", cov_drive)
    key_i, key_j = E(i), E(j)
    H_i, H_j = -phi * np.eye(6), np.eye(6)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: Optional[list]) -> np.ndarray:
        if H is not None:
            H[0] = H_i
            H[1] = H_j
        return values.atVector(key_j) - phi * values.atVector(key_i)

    graph.add(gtsam.CustomFactor(gtsam.noiseModel.Gaussian.Covariance(cov), [key_i, key_j], error))


def add_imu(graph: gtsam.NonlinearFactorGraph, i: int, j: int,
            pim: gtsam.PreintegratedCombinedMeasurements) -> None:
    """Combined IMU factor between states i and j (pose, velocity and bias random walk)."""
    graph.add(gtsam.CombinedImuFactor(X(i), V(i), X(j), V(j), B(i), B(j), pim))


def add_imu_gap(graph: gtsam.NonlinearFactorGraph, i: int, j: int, dt_s: float,
                cfg: GraphConfig) -> None:
    """Bridge velocity and bias over an interval without IMU data.

    Velocity and bias are random walks over ``dt_s``: ``V(j) - V(i) ~ N(0, sv^2 dt)`` and
    ``B(j) - B(i) ~ N(0, rw^2 dt)``, so the states stay observable and the chain continues.
    """
    dt_s = float(dt_s)
    if not dt_s > 0:
        raise ValueError(f"IMU gap X({i})-X({j}): expected dt > 0 s, got {dt_s}")
    sq = np.sqrt(dt_s)
    vel_noise = _diagonal("IMU gap velocity sigma", np.full(3, cfg.imu_gap_velocity_sigma_mps * sq), 3)
    graph.add(gtsam.BetweenFactorVector(V(i), V(j), np.zeros(3), vel_noise))
    rw = np.r_[np.full(3, cfg.accel_bias_random_walk), np.full(3, cfg.gyro_bias_random_walk)]
    bias_noise = _diagonal("IMU gap bias sigma", rw * sq, 6)
    graph.add(gtsam.BetweenFactorConstantBias(B(i), B(j), gtsam.imuBias.ConstantBias(), bias_noise))


def _gnss_noise(pos_name: str, pos_enu: np.ndarray,
                sigma_m: np.ndarray) -> tuple[np.ndarray, gtsam.noiseModel.Base]:
    pos_enu = np.asarray(pos_enu, dtype=float)
    check_shape(pos_name, pos_enu, (3,))
    check_finite(pos_name, pos_enu)
    return pos_enu, _diagonal(f"{pos_name} sigma [m]", sigma_m, 3)


def add_gnss(graph: gtsam.NonlinearFactorGraph, k: int, pos_enu: np.ndarray, sigma_m: np.ndarray,
             lever_arm_b: Optional[np.ndarray] = None, kernel: RobustKernel = RobustKernel.NONE,
             k_sigma: float = 1.345) -> None:
    """GNSS antenna position (3,) [m] on ``X(k)``; ``lever_arm_b`` (3,) [m] antenna in body frame.

    ``GPSFactorArm`` predicts ``t_w_b + R_w_b @ lever_arm_b``; with a zero arm the plain
    ``GPSFactor`` (``t_w_b``) is used. ``kernel`` (width ``k_sigma``) bounds an outlier's pull.
    """
    pos_enu, noise = _gnss_noise(f"GNSS on X({k}) pos_enu [m]", pos_enu, sigma_m)
    noise = robust(noise, kernel, k_sigma)
    arm = np.zeros(3) if lever_arm_b is None else np.asarray(lever_arm_b, dtype=float)
    check_shape("GNSS lever arm [m]", arm, (3,))
    if np.any(arm != 0.0):
        graph.add(gtsam.GPSFactorArm(X(k), pos_enu, arm, noise))
    else:
        graph.add(gtsam.GPSFactor(X(k), pos_enu, noise))


def add_gnss_interpolated(graph: gtsam.NonlinearFactorGraph, i: int, j: int, alpha: float,
                          pos_enu: np.ndarray, sigma_m: np.ndarray,
                          lever_arm_b: Optional[np.ndarray] = None,
                          kernel: RobustKernel = RobustKernel.NONE, k_sigma: float = 1.345) -> None:
    """GNSS fix taken at fraction ``alpha`` in [0, 1] of the way from state i to state j.

    Predicted antenna position ``(1 - a) t_i + a t_j + R_n @ arm`` with ``R_n`` the rotation of
    the nearer state (rotation changes little within one 0.25 s interval). Jacobians w.r.t. the
    Pose3 right perturbation ``[omega, v]``: ``dt/dv = R``, ``d(R arm)/domega = -R [arm]x``.
    """
    alpha = float(alpha)
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"GNSS between X({i})-X({j}): expected alpha in [0, 1], got {alpha}")
    pos_enu, noise = _gnss_noise(f"GNSS between X({i})-X({j}) pos_enu [m]", pos_enu, sigma_m)
    noise = robust(noise, kernel, k_sigma)
    arm = np.zeros(3) if lever_arm_b is None else np.asarray(lever_arm_b, dtype=float)
    check_shape("GNSS lever arm [m]", arm, (3,))
    arm_hat = np.array([[0.0, -arm[2], arm[1]], [arm[2], 0.0, -arm[0]], [-arm[1], arm[0], 0.0]])
    near_j = alpha >= 0.5
    key_i, key_j = X(i), X(j)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: Optional[list]) -> np.ndarray:
        Pi, Pj = values.atPose3(key_i), values.atPose3(key_j)
        Ri, Rj = Pi.rotation().matrix(), Pj.rotation().matrix()
        Rn = Rj if near_j else Ri
        pred = (1.0 - alpha) * Pi.translation() + alpha * Pj.translation() + Rn @ arm
        if H is not None:
            Hi = np.zeros((3, 6))
            Hj = np.zeros((3, 6))
            Hi[:, 3:] = (1.0 - alpha) * Ri
            Hj[:, 3:] = alpha * Rj
            (Hj if near_j else Hi)[:, :3] = -Rn @ arm_hat
            H[0] = Hi
            H[1] = Hj
        return pred - pos_enu

    graph.add(gtsam.CustomFactor(noise, [key_i, key_j], error))
