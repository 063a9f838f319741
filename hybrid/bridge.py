"""THE conversion point between the network's pose/covariance and GTSAM's: no other module
reorders covariance components, so the two orders cannot be mixed up elsewhere.

Network side: a relative pose of the *radar* frame as ``[x, y, z, roll, pitch, yaw]`` (6,)
(``R = Rz(yaw) Ry(pitch) Rx(roll)``, metres and radians) with a (6, 6) covariance in that same
``[t, rpy]`` order.

GTSAM side (``graphs.types.RelativePoseMeasurement``): the relative pose of the *body* frame
``T_b_b' = T_b_r @ T_r_r' @ inv(T_b_r)`` with a (6, 6) covariance of the between factor's error
``Log(T_meas^-1 @ T)`` in the tangent order ``[omega (rad), v (m)]`` at the measurement.

The covariance is mapped with first-order Jacobians, in two steps:

1. ``[t, rpy] -> [omega, v]`` in the radar frame, at the measurement:
   ``J = d Log(T_m^-1 @ vec_to_pose(v_m + dv)) / d dv = [[0, E(rpy)], [R_m^T, 0]]`` where
   ``E`` maps ZYX Euler-angle rates to body angular velocity.
2. radar -> body: ``T_b_b'(xi_b) = T_b_b' Exp(Ad(T_b_r) xi_r)``, so ``C_b = Ad C_r Ad^T`` with
   ``Ad(T) = [[R, 0], [[t]x R, R]]`` in ``[omega, v]`` order.

This module imports numpy, gtsam-free ``graphs.types`` and ``hybrid.geometry``; never torch.
"""
from __future__ import annotations

from typing import Any, Optional

import numpy as np

from graphs.types import RelativePoseMeasurement
from hybrid.errors import GraphError
from hybrid.geometry import hat, inverse, pose_to_vec, vec_to_pose

# Below this |det J| the Euler parameterisation is at gimbal lock (|pitch| -> 90 deg).
_MIN_ABS_DET = 1e-6


def _check(name: str, a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.shape != shape:
        raise GraphError(f"bridge: {name} expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise GraphError(f"bridge: {name} holds NaN/inf values")
    return a


def euler_rate_matrix(rpy: np.ndarray) -> np.ndarray:
    """(3, 3) ``E`` with ``omega_body = E @ d[roll, pitch, yaw]`` for ``R = Rz Ry Rx``."""
    r, p = float(rpy[0]), float(rpy[1])
    cr, sr, cp, sp = np.cos(r), np.sin(r), np.cos(p), np.sin(p)
    return np.array([[1.0, 0.0, -sp], [0.0, cr, sr * cp], [0.0, -sr, cr * cp]])


def vec_to_tangent_jacobian(pose_vec: np.ndarray) -> np.ndarray:
    """(6, 6) ``d xi / d [t, rpy]`` at ``pose_vec`` (6,), ``xi = Log(T_m^-1 T) = [omega, v]``."""
    pose_vec = _check("pose [x, y, z, roll, pitch, yaw]", pose_vec, (6,))
    R_m = vec_to_pose(pose_vec)[:3, :3]
    J = np.zeros((6, 6))
    J[:3, 3:] = euler_rate_matrix(pose_vec[3:])
    J[3:, :3] = R_m.T
    return J


def adjoint(T_a_b: np.ndarray) -> np.ndarray:
    """(6, 6) adjoint of ``T_a_b`` in ``[omega, v]`` order: ``T_a_b Exp(xi) T_a_b^-1 = Exp(Ad xi)``."""
    R, t = T_a_b[:3, :3], T_a_b[:3, 3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[3:, 3:] = R
    Ad[3:, :3] = hat(t) @ R
    return Ad


def network_cov_to_tangent(pose_vec: np.ndarray, cov_t_rpy: np.ndarray) -> np.ndarray:
    """(6, 6) ``[t, rpy]`` covariance -> (6, 6) ``[omega, v]`` at the measurement (same frame)."""
    J = vec_to_tangent_jacobian(pose_vec)
    cov = _check("covariance [t, rpy]", cov_t_rpy, (6, 6))
    out = J @ cov @ J.T
    return 0.5 * (out + out.T)


def tangent_cov_to_network(pose_vec: np.ndarray, cov_rot_trans: np.ndarray) -> np.ndarray:
    """Inverse of :func:`network_cov_to_tangent`: ``[omega, v]`` -> ``[t, rpy]`` (6, 6)."""
    J = vec_to_tangent_jacobian(pose_vec)
    det = abs(np.linalg.det(J))
    if det < _MIN_ABS_DET:
        raise GraphError(f"bridge: Euler angles at gimbal lock (pitch {np.degrees(pose_vec[4]):.2f} deg, "
                         f"|det J| = {det:.1e}); [t, rpy] covariance undefined")
    Jinv = np.linalg.inv(J)
    cov = _check("covariance [rot, trans]", cov_rot_trans, (6, 6))
    out = Jinv @ cov @ Jinv.T
    return 0.5 * (out + out.T)


# The permutation between the two component orders, [t(3), r(3)] <-> [rot(3), trans(3)].
_T_R_TO_ROT_TRANS = np.r_[3, 4, 5, 0, 1, 2]


def swap_blocks(cov: np.ndarray) -> np.ndarray:
    """(6, 6) ``cov`` with its translation and rotation blocks swapped: ``[t, r]`` order to
    ``[rot, trans]`` and back (the permutation is its own inverse). Only the order changes, no
    Jacobian: for per-component sigma floors that GTSAM's order names."""
    cov = np.asarray(cov, dtype=float)
    return cov[np.ix_(_T_R_TO_ROT_TRANS, _T_R_TO_ROT_TRANS)]


def network_measures(model_cfg: Any) -> dict[str, bool]:
    """What a RaCI-Net measures, as :func:`network_to_measurement` takes it: its rotation unless
    it is the integrated gyro's (``ModelConfig.rotation_from_gyro``), and only the radar's plane
    without the camera."""
    return {"rotation_measured": not model_cfg.rotation_from_gyro, "planar": not model_cfg.use_camera}


def network_to_measurement(pose_r: np.ndarray, cov_t_rpy_r: np.ndarray, T_b_r: np.ndarray,
                           t0_us: int, t1_us: int, i: Optional[int] = None,
                           j: Optional[int] = None, rotation_measured: bool = True,
                           planar: bool = False) -> RelativePoseMeasurement:
    """Network output (radar frame, ``[t, rpy]``) -> body-frame GTSAM relative-pose measurement.

    Args:
        pose_r: (6,) ``[x, y, z, roll, pitch, yaw]`` of ``T_r_r'`` [m, rad].
        cov_t_rpy_r: (6, 6) its covariance in the same order.
        T_b_r: (4, 4) extrinsic ``T_applanix_radar``.
        t0_us, t1_us: stamps of the two radar scans; i, j optional state indices.
        rotation_measured: False when the network's rotation is the integrated gyro's
            (:attr:`network.config.ModelConfig.rotation_from_gyro`).
        planar: True when the network sees the radar's plane only (no camera).
    Raises:
        GraphError: wrong shapes, NaN, or a covariance that is not symmetric positive definite.
    """
    pose_r = _check("pose [x, y, z, roll, pitch, yaw]", pose_r, (6,))
    T_b_r = _check("T_b_r", T_b_r, (4, 4))
    cov_r = network_cov_to_tangent(pose_r, cov_t_rpy_r)
    T_b_b1 = T_b_r @ vec_to_pose(pose_r) @ inverse(T_b_r)
    Ad = adjoint(T_b_r)
    cov_b = Ad @ cov_r @ Ad.T
    try:
        return RelativePoseMeasurement(int(t0_us), int(t1_us), T_b_b1, 0.5 * (cov_b + cov_b.T), i=i, j=j,
                                       rotation_measured=bool(rotation_measured), planar=bool(planar))
    except ValueError as err:
        raise GraphError(f"bridge: network output for radar frames [{int(t0_us)}, {int(t1_us)}] us: "
                         f"{err}") from err


def measurement_to_network(T_b_b1: np.ndarray, cov_rot_trans_b: np.ndarray,
                           T_b_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame pose (4, 4) + ``[rot, trans]`` covariance (6, 6) (e.g. a GTSAM marginal or a
    :class:`RelativePoseMeasurement`) -> radar-frame ``[t, rpy]`` (6,) and its covariance (6, 6)."""
    T_b_b1 = _check("T_b_b'", T_b_b1, (4, 4))
    T_b_r = _check("T_b_r", T_b_r, (4, 4))
    cov_b = _check("covariance [rot, trans]", cov_rot_trans_b, (6, 6))
    Ad_inv = adjoint(inverse(T_b_r))
    cov_r = Ad_inv @ cov_b @ Ad_inv.T
    pose_r = pose_to_vec(inverse(T_b_r) @ T_b_b1 @ T_b_r)
    return pose_r, tangent_cov_to_network(pose_r, cov_r)
