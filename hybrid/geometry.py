"""SO(3)/SE(3) tools, Euler angles in the paper's convention, and the Boreas pose convention.

Conventions (used everywhere in the project):

* A pose is a 4x4 homogeneous matrix ``T_a_b`` that maps coordinates in frame ``b`` into frame
  ``a`` (``p_a = T_a_b @ p_b``). Its columns 0-2 are the axes of ``b`` expressed in ``a``.
* The relative pose of an estimation frame is ``T_k_k1 = inv(T_w_k) @ T_w_k1`` (the pose of the
  later sensor frame in the earlier one).
* The network's 6-vector is ``[t(3), r(3)]`` = ``[x, y, z, roll, pitch, yaw]`` with
  ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (intrinsic Z-Y'-X'', as in the paper).
* Tangent vectors of SE(3) use GTSAM's order ``xi = [omega(3), v(3)]`` (rotation first); see
  ``hybrid/bridge.py`` for the single conversion point between network and GTSAM covariances.
* Boreas pose CSVs store ``roll, pitch, heading`` such that
  ``R_enu_sensor = Rx(roll)^T @ Ry(pitch)^T @ Rz(heading)^T`` (DESIGN §4); i.e. ``Rz Ry Rx`` maps
  ENU into the sensor frame. :func:`boreas_rotation` / :func:`boreas_angles` are the only place
  this convention lives.

Functions accept a single item or a leading batch dimension where noted (``(..., 3)``). Unit
quaternions are Hamilton ``[qx, qy, qz, qw]`` (scalar last, as TUM files hold them).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

_EPS = 1e-9


def rot_x(a: float) -> np.ndarray:
    """Active rotation about x by ``a`` [rad]."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Active rotation about y by ``a`` [rad]."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Active rotation about z by ``a`` [rad]."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def hat(w: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix of ``w``: (..., 3) -> (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def vee(W: np.ndarray) -> np.ndarray:
    """Inverse of :func:`hat`: (..., 3, 3) -> (..., 3)."""
    W = np.asarray(W, dtype=float)
    return np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], axis=-1)


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vector (..., 3) [rad] -> rotation matrix (..., 3, 3)."""
    phi = np.asarray(phi, dtype=float)
    return Rotation.from_rotvec(phi.reshape(-1, 3)).as_matrix().reshape(phi.shape[:-1] + (3, 3))


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (..., 3, 3) -> rotation vector (..., 3) [rad], angle in [0, pi].

    Goes through the unit quaternion (scipy): the angle is ``2 atan2(|v|, w)``, which keeps full
    precision near pi, where the trace/skew formula loses it (radar z points down in Boreas, so
    absolute radar rotations sit near pi). At exactly pi the sign of the axis is arbitrary.
    """
    R = np.asarray(R, dtype=float)
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(R.shape[:-2] + (3,))


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle [rad] of rotation(s) (..., 3, 3), as the KITTI devkit computes it."""
    R = np.asarray(R, dtype=float)
    d = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    return np.arccos(np.clip(d, -1.0, 1.0))


def _left_jacobian(phi: np.ndarray) -> np.ndarray:
    theta = float(np.linalg.norm(phi))
    K = hat(phi)
    if theta < 1e-6:
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return (
        np.eye(3)
        + (1.0 - np.cos(theta)) / theta**2 * K
        + (theta - np.sin(theta)) / theta**3 * (K @ K)
    )


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """Tangent (6,) in GTSAM order ``[omega, v]`` -> 4x4 pose."""
    xi = np.asarray(xi, dtype=float)
    if xi.shape != (6,):
        raise ValueError(f"se3_exp expects shape (6,), got {xi.shape}")
    T = np.eye(4)
    T[:3, :3] = so3_exp(xi[:3])
    T[:3, 3] = _left_jacobian(xi[:3]) @ xi[3:]
    return T


def se3_log(T: np.ndarray) -> np.ndarray:
    """4x4 pose -> tangent (6,) in GTSAM order ``[omega, v]``."""
    T = np.asarray(T, dtype=float)
    phi = so3_log(T[:3, :3])
    v = np.linalg.solve(_left_jacobian(phi), T[:3, 3])
    return np.concatenate([phi, v])


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Build 4x4 poses from rotations (..., 3, 3) and translations (..., 3)."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transform(s) (..., 4, 4), exact (no general matrix inverse)."""
    T = np.asarray(T, dtype=float)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_pose(Rt, -(Rt @ T[..., :3, 3:4])[..., 0])


def relative(T_w_a: np.ndarray, T_w_b: np.ndarray) -> np.ndarray:
    """``T_a_b = inv(T_w_a) @ T_w_b`` (batched)."""
    return inverse(T_w_a) @ np.asarray(T_w_b, dtype=float)


def orthonormalize(R: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (SVD), for accumulated or parsed rotations (..., 3, 3)."""
    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=float))
    D = np.ones(U.shape[:-1])
    D[..., -1] = np.sign(np.linalg.det(U @ Vt))
    return (U * D[..., None, :]) @ Vt


def euler_to_rot(rpy: np.ndarray) -> np.ndarray:
    """``[roll, pitch, yaw]`` (..., 3) [rad] -> ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (..., 3, 3)."""
    rpy = np.asarray(rpy, dtype=float)
    r, p, y = rpy[..., 0], rpy[..., 1], rpy[..., 2]
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    R = np.empty(rpy.shape[:-1] + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


def rot_to_euler(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`euler_to_rot`: (..., 3, 3) -> ``[roll, pitch, yaw]`` (..., 3) [rad].

    Pitch is in [-pi/2, pi/2]; at the gimbal-lock singularity roll is set to 0.
    """
    R = np.asarray(R, dtype=float)
    sp = np.clip(-R[..., 2, 0], -1.0, 1.0)
    pitch = np.arcsin(sp)
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    lock = np.abs(sp) > 1.0 - 1e-12
    if np.any(lock):
        yaw = np.where(lock, np.arctan2(-R[..., 0, 1], R[..., 1, 1]), yaw)
        roll = np.where(lock, 0.0, roll)
    return np.stack([roll, pitch, yaw], axis=-1)


def pose_to_vec(T: np.ndarray) -> np.ndarray:
    """Pose(s) (..., 4, 4) -> the network's ``[x, y, z, roll, pitch, yaw]`` (..., 6)."""
    T = np.asarray(T, dtype=float)
    return np.concatenate([T[..., :3, 3], rot_to_euler(T[..., :3, :3])], axis=-1)


def vec_to_pose(v: np.ndarray) -> np.ndarray:
    """The network's ``[x, y, z, roll, pitch, yaw]`` (..., 6) -> pose(s) (..., 4, 4)."""
    v = np.asarray(v, dtype=float)
    return make_pose(euler_to_rot(v[..., 3:]), v[..., :3])


def boreas_rotation(roll: np.ndarray, pitch: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Boreas CSV angles -> ``R_enu_sensor`` = ``Rx(roll)^T Ry(pitch)^T Rz(heading)^T`` (DESIGN §4)."""
    rpy = np.stack(np.broadcast_arrays(np.asarray(roll, float), np.asarray(pitch, float),
                                       np.asarray(heading, float)), axis=-1)
    # Rz(h) Ry(p) Rx(r) is exactly euler_to_rot([r, p, h]); Boreas stores its transpose.
    return np.swapaxes(euler_to_rot(rpy), -1, -2)


def boreas_angles(R_enu_sensor: np.ndarray) -> np.ndarray:
    """Inverse of :func:`boreas_rotation`: (..., 3, 3) -> ``[roll, pitch, heading]`` (..., 3)."""
    return rot_to_euler(np.swapaxes(np.asarray(R_enu_sensor, float), -1, -2))


def compose_relative(T_w_0: np.ndarray, T_rel: np.ndarray) -> np.ndarray:
    """Chain relative poses (N, 4, 4) from ``T_w_0`` -> absolute poses (N + 1, 4, 4)."""
    T_rel = np.asarray(T_rel, dtype=float)
    out = np.empty((T_rel.shape[0] + 1, 4, 4))
    out[0] = T_w_0
    for i, Ti in enumerate(T_rel):
        out[i + 1] = out[i] @ Ti
    return out


def interpolate_poses(t_src: np.ndarray, T_src: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """Interpolate poses at ``t_query`` (linear in translation, geodesic in rotation).

    ``t_src`` must be strictly increasing; queries outside are clamped to the ends.
    """
    t_src = np.asarray(t_src, dtype=float)
    t_query = np.asarray(t_query, dtype=float)
    T_src = np.asarray(T_src, dtype=float)
    idx = np.clip(np.searchsorted(t_src, t_query, side="right") - 1, 0, len(t_src) - 2)
    t0, t1 = t_src[idx], t_src[idx + 1]
    alpha = np.clip((t_query - t0) / np.maximum(t1 - t0, _EPS), 0.0, 1.0)
    A, B = T_src[idx], T_src[idx + 1]
    dR = so3_exp(alpha[:, None] * so3_log(np.swapaxes(A[:, :3, :3], -1, -2) @ B[:, :3, :3]))
    t = (1.0 - alpha)[:, None] * A[:, :3, 3] + alpha[:, None] * B[:, :3, 3]
    return make_pose(A[:, :3, :3] @ dR, t)


def quat_to_rot(q_xyzw: np.ndarray) -> np.ndarray:
    """Hamilton quaternion ``[qx, qy, qz, qw]`` (normalised here) -> rotation (3, 3)."""
    x, y, z, w = q_xyzw / np.linalg.norm(q_xyzw)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def rot_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) -> unit quaternion ``[qx, qy, qz, qw]`` with ``qw >= 0`` (Shepperd)."""
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q
