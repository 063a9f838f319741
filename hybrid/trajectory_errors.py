"""Errors of a predicted trajectory against the ground truth: the association at the
ground-truth stamps, ATE and RPE.

Association: the ground-truth stamps are the reference. A ground-truth stamp present in the
prediction uses that prediction pose exactly; otherwise the prediction is interpolated there
(linear translation, geodesic rotation). Ground-truth stamps outside the prediction's time span
are dropped (no extrapolation); fewer than 2 matched poses is a :class:`~hybrid.errors.SyncError`.

ATE: RMSE of position errors after aligning the prediction to the ground truth with the SE(3)
(rotation + translation, *no scale*) Umeyama/Kabsch least-squares fit over all matched positions
(``evo_ape tum gt.tum pred.tum -a``); also reported without optimisation, anchored so that the
first predicted pose equals the first ground-truth pose. RPE at frame delta ``D``: for all ``k``,
``E_k = inv(inv(G_k) G_{k+D}) @ (inv(P_k) P_{k+D})``; RMSE of ``|trans(E_k)|`` [m] and of its
rotation angle [deg].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid.errors import SyncError
from hybrid.geometry import interpolate_poses, inverse, make_pose, rotation_angle
from hybrid.trajectory import Trajectory


@dataclass(frozen=True)
class AteResult:
    """Absolute trajectory error.

    Attributes:
        rmse_m: position RMSE after SE(3) (no scale) alignment [m].
        rmse_anchored_m: position RMSE with the first poses made equal, no optimisation [m].
        T_gt_pred: (4, 4) the aligning transform (prediction world -> ground-truth world).
        n_poses: number of matched poses.
    """

    rmse_m: float
    rmse_anchored_m: float
    T_gt_pred: np.ndarray
    n_poses: int


@dataclass(frozen=True)
class RpeResult:
    """Relative pose error at a frame delta.

    Attributes:
        trans_rmse_m: RMSE of the relative translation error [m].
        rot_rmse_deg: RMSE of the relative rotation error angle [deg].
        delta_frames: frame delta ``D``.
        n_pairs: number of pose pairs.
    """

    trans_rmse_m: float
    rot_rmse_deg: float
    delta_frames: int
    n_pairs: int


def associate(traj_gt: Trajectory, traj_pred: Trajectory) -> tuple[Trajectory, Trajectory]:
    """Match prediction to ground truth at the ground-truth stamps (see module docstring).

    Returns:
        ``(gt, pred)`` with identical stamps: exact prediction poses where stamps coincide,
        interpolated ones elsewhere; gt stamps outside the prediction span dropped.

    Raises:
        SyncError: fewer than 2 ground-truth stamps inside the prediction span.
    """
    t_gt, t_pred = traj_gt.t_us, traj_pred.t_us
    inside = (t_gt >= t_pred[0]) & (t_gt <= t_pred[-1])
    if np.count_nonzero(inside) < 2:
        raise SyncError(
            f"prediction [{int(t_pred[0])}, {int(t_pred[-1])}] us overlaps the ground truth "
            f"[{int(t_gt[0])}, {int(t_gt[-1])}] us at {np.count_nonzero(inside)} stamps; need >= 2"
        )
    gt = traj_gt[inside]
    idx = np.clip(np.searchsorted(t_pred, gt.t_us), 0, len(t_pred) - 1)
    exact = t_pred[idx] == gt.t_us
    T_pred = np.empty((len(gt), 4, 4))
    T_pred[exact] = traj_pred.T_world_sensor[idx[exact]]
    if not np.all(exact):
        if len(traj_pred) < 2:
            raise SyncError("a single-pose prediction cannot be interpolated at the ground-truth stamps")
        T_pred[~exact] = interpolate_poses(t_pred, traj_pred.T_world_sensor, gt.t_us[~exact])
    return gt, Trajectory(gt.t_us, T_pred)


def umeyama_se3(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Least-squares rigid transform (no scale) ``T`` (4, 4) minimising ``sum |dst - T src|^2``.

    Args:
        src, dst: (N, 3) corresponding points, N >= 3 (not all collinear for a unique answer).
    """
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3:
        raise ValueError(f"umeyama_se3: expected two (N, 3) arrays, got {src.shape} and {dst.shape}")
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    H = (dst - mu_d).T @ (src - mu_s)  # cross-covariance (3, 3)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])  # proper rotation (det +1)
    R = U @ D @ Vt
    return make_pose(R, mu_d - R @ mu_s)


def ate(traj_gt: Trajectory, traj_pred: Trajectory) -> AteResult:
    """Absolute trajectory error (module docstring): SE(3)-aligned and first-pose-anchored RMSE."""
    gt, pred = associate(traj_gt, traj_pred)
    p_gt, p_pred = gt.positions, pred.positions
    T_gt_pred = umeyama_se3(p_pred, p_gt) if len(gt) >= 3 else gt.T_world_sensor[0] @ inverse(
        pred.T_world_sensor[0])
    aligned = p_pred @ T_gt_pred[:3, :3].T + T_gt_pred[:3, 3]
    T_anchor = gt.T_world_sensor[0] @ inverse(pred.T_world_sensor[0])
    anchored = p_pred @ T_anchor[:3, :3].T + T_anchor[:3, 3]
    rmse = float(np.sqrt(np.mean(np.sum((aligned - p_gt) ** 2, axis=1))))
    rmse_anchored = float(np.sqrt(np.mean(np.sum((anchored - p_gt) ** 2, axis=1))))
    return AteResult(rmse, rmse_anchored, T_gt_pred, len(gt))


def rpe(traj_gt: Trajectory, traj_pred: Trajectory, delta_frames: int = 1) -> RpeResult:
    """Relative pose error at ``delta_frames`` (module docstring), after stamp association.

    Raises:
        ValueError: ``delta_frames < 1``.
        SyncError: fewer than ``delta_frames + 1`` matched poses.
    """
    if delta_frames < 1:
        raise ValueError(f"rpe: delta_frames must be >= 1, got {delta_frames}")
    gt, pred = associate(traj_gt, traj_pred)
    if len(gt) <= delta_frames:
        raise SyncError(f"rpe: {len(gt)} matched poses, need more than delta_frames={delta_frames}")
    G, P = gt.T_world_sensor, pred.T_world_sensor
    d_gt = inverse(G[:-delta_frames]) @ G[delta_frames:]
    d_pred = inverse(P[:-delta_frames]) @ P[delta_frames:]
    E = inverse(d_gt) @ d_pred
    trans = np.linalg.norm(E[:, :3, 3], axis=1)
    rot = np.degrees(rotation_angle(E[:, :3, :3]))
    return RpeResult(float(np.sqrt(np.mean(trans**2))), float(np.sqrt(np.mean(rot**2))),
                     int(delta_frames), int(E.shape[0]))
