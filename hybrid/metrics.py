"""Odometry metrics: the KITTI metric as pyboreas computes it (3D and 2D), ATE, RPE and NEES.

KITTI odometry metric (pyboreas ``eval/odometry.py``, DESIGN §4)
-----------------------------------------------------------------
For ground-truth poses ``G_k`` and predicted poses ``P_k`` (both ``T_world_sensor``, matched by
stamp), path distance ``d_k`` along the ground truth, every ``step``-th frame ``f`` (10 in 3D, 4
in 2D) and every length ``L`` in 100, 200, ..., 800 m: the last frame ``l`` is the first with
``d_l > d_f + L`` (segments running past the end are skipped), and::

    delta_gt   = inv(G_f) @ G_l          delta_pred = inv(P_f) @ P_l
    E          = inv(delta_pred) @ delta_gt
    t_err      = |trans(E)| / L          r_err = acos(clip((trace(R_E) - 1) / 2)) / L

averaged over all segments of the sequence (``t`` in %, ``r`` in deg/m; x100 for deg/100 m).
A per-length table averages the segments of each length.

Verified on the real pyboreas fixture (``tests/test_metrics.py``):
``shared/boreas-demo/pred/3d/boreas-2021-08-05-13-34.txt`` gives 1.10937 % and 0.0044210 deg/m
against the reference 1.1094 % / 0.00442 deg/m. The variant that matches is the one above with
``G = T_enu_lidar @ inv(T_applanix_lidar)`` (Applanix frame in ENU, i.e. pyboreas'
``T_applanix_lidar @ inv(T_enu_lidar)`` inverted). Alternatives give: ``delta = inv(G_l) @ G_f``
or ``E = delta_gt @ inv(delta_pred)`` 1.0945 %; ``T_applanix_lidar`` instead of its inverse
119.8 %; left instead of right multiplication 64.3 %. The camera-span crop does not change this
sequence (the lidar span lies inside the camera span).

2D (``dim=2``): as pyboreas does for radar odometry, each ground-truth pose is flattened before
the metric: Boreas ``roll, pitch, heading`` are extracted, roll and pitch rounded to the nearest
multiple of pi, the rotation rebuilt, and z set to 0. pyboreas does *not* flatten the prediction
(a 2D method's output is planar already); ``flatten_pred=True`` flattens it too.

Association of prediction and ground truth
------------------------------------------
The ground-truth stamps are the reference. A ground-truth stamp present in the prediction uses
that prediction pose exactly; otherwise the prediction is interpolated there (linear translation,
geodesic rotation). Ground-truth stamps outside the prediction's time span are dropped (no
extrapolation); fewer than 2 matched poses is a :class:`~hybrid.errors.SyncError`.

ATE and RPE
-----------
ATE: RMSE of position errors after aligning the prediction to the ground truth with the SE(3)
(rotation + translation, *no scale*) Umeyama/Kabsch least-squares fit over all matched positions;
also reported without optimisation, anchored so that the first predicted pose equals the first
ground-truth pose. RPE at frame delta ``D``: for all ``k``,
``E_k = inv(inv(G_k) G_{k+D}) @ (inv(P_k) P_{k+D})``; RMSE of ``|trans(E_k)|`` [m] and of its
rotation angle [deg].
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybrid.constants import KITTI_LENGTHS_M
from hybrid.data.calib import check_rigid, read_calibration, read_matrix
from hybrid.data.poses import read_pose_csv
from hybrid.errors import DataError, SyncError
from hybrid.geometry import (boreas_angles, boreas_rotation, interpolate_poses, inverse, make_pose,
                             rotation_angle)
from hybrid.trajectory import Trajectory, read_boreas_odometry

KITTI_STEP_3D = 10  # first frame every 10 frames (10 Hz lidar/camera: 1 s)
KITTI_STEP_2D = 4  # first frame every 4 frames (4 Hz radar: 1 s)


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class KittiResult:
    """KITTI odometry errors of one sequence.

    Attributes:
        t_err_pct: mean translational error over all segments [%].
        r_err_deg_per_m: mean rotational error over all segments [deg/m].
        per_length: one dict per segment length that has segments:
            ``{length_m, t_err_pct, r_err_deg_per_100m, n_segments}``.
        n_segments: number of segments averaged.
    """

    t_err_pct: float
    r_err_deg_per_m: float
    per_length: list[dict[str, float | int]] = field(default_factory=list)
    n_segments: int = 0

    @property
    def r_err_deg_per_100m(self) -> float:
        """Mean rotational error [deg/100 m] (the unit of the RaCI-Net paper)."""
        return 100.0 * self.r_err_deg_per_m

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict with keys ``t_err_pct, r_err_deg_per_m, r_err_deg_per_100m, per_length``."""
        return {
            "t_err_pct": float(self.t_err_pct),
            "r_err_deg_per_m": float(self.r_err_deg_per_m),
            "r_err_deg_per_100m": float(self.r_err_deg_per_100m),
            "per_length": [dict(row) for row in self.per_length],
        }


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


# --------------------------------------------------------------------------------------------
# Association and 2D flattening
# --------------------------------------------------------------------------------------------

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


def flatten_2d(T_world_sensor: np.ndarray) -> np.ndarray:
    """pyboreas' dim=2 flattening: z = 0, Boreas roll/pitch rounded to multiples of pi. (N,4,4)."""
    rph = boreas_angles(T_world_sensor[:, :3, :3])
    roll = np.round(rph[:, 0] / np.pi) * np.pi
    pitch = np.round(rph[:, 1] / np.pi) * np.pi
    t = T_world_sensor[:, :3, 3].copy()
    t[:, 2] = 0.0
    return make_pose(boreas_rotation(roll, pitch, rph[:, 2]), t)


# --------------------------------------------------------------------------------------------
# KITTI metric
# --------------------------------------------------------------------------------------------

def _segments(dist_m: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(first, last, length_m) of every KITTI segment; last = first frame with d > d_first + L."""
    first = np.arange(0, dist_m.shape[0], step)
    F, Lf, Lm = [], [], []
    for length in KITTI_LENGTHS_M:
        last = np.searchsorted(dist_m, dist_m[first] + length, side="right")
        ok = last < dist_m.shape[0]
        F.append(first[ok])
        Lf.append(last[ok])
        Lm.append(np.full(int(ok.sum()), float(length)))
    # Order by first frame, then length, as pyboreas iterates (only matters for the error list).
    F_, Lf_, Lm_ = (np.concatenate(a) for a in (F, Lf, Lm))
    order = np.lexsort((Lm_, F_))
    return F_[order], Lf_[order], Lm_[order]


def segment_errors(G: np.ndarray, P: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """KITTI segment errors of matched pose arrays ``G``, ``P`` (N, 4, 4) ``T_world_sensor``.

    Returns:
        ``(length_m, t_err, r_err)`` per segment, each (S,): segment length [m], translational
        error per metre [m/m] and rotational error per metre [rad/m].
    """
    pos = G[:, :3, 3]
    dist_m = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos, axis=0), axis=1))])
    first, last, length_m = _segments(dist_m, step)
    delta_gt = inverse(G[first]) @ G[last]
    delta_pred = inverse(P[first]) @ P[last]
    E = inverse(delta_pred) @ delta_gt
    t_err = np.linalg.norm(E[:, :3, 3], axis=1) / length_m
    r_err = rotation_angle(E[:, :3, :3]) / length_m
    return length_m, t_err, r_err


def kitti_metrics(traj_gt: Trajectory, traj_pred: Trajectory, dim: int = 3,
                  flatten_pred: bool = False) -> KittiResult:
    """KITTI odometry metric of ``traj_pred`` against ``traj_gt`` (pyboreas-compatible).

    Args:
        traj_gt: ground truth ``T_world_sensor``.
        traj_pred: prediction ``T_world_sensor`` of the same sensor frame; its world frame may
            differ from the ground truth's (the metric only uses relative poses).
        dim: 3 (segments every 10 frames) or 2 (every 4 frames; ground truth flattened).
        flatten_pred: in 2D, flatten the prediction too (pyboreas does not).

    Raises:
        ValueError: ``dim`` not 2 or 3.
        SyncError: prediction and ground truth do not overlap.
        DataError: the ground truth is shorter than the shortest segment (100 m).
    """
    if dim not in (2, 3):
        raise ValueError(f"kitti_metrics: dim must be 2 or 3, got {dim}")
    gt, pred = associate(traj_gt, traj_pred)
    G, P = gt.T_world_sensor, pred.T_world_sensor
    if dim == 2:
        G = flatten_2d(G)
        if flatten_pred:
            P = flatten_2d(P)
    length_m, t_err, r_err = segment_errors(G, P, KITTI_STEP_3D if dim == 3 else KITTI_STEP_2D)
    if length_m.size == 0:
        raise DataError(
            f"kitti_metrics: ground-truth path of {gt.path_length_m():.1f} m over {len(gt)} matched "
            f"poses is shorter than the shortest KITTI segment ({KITTI_LENGTHS_M[0]} m)"
        )
    per_length = []
    for length in KITTI_LENGTHS_M:
        sel = length_m == length
        if np.any(sel):
            per_length.append({
                "length_m": int(length),
                "t_err_pct": float(100.0 * t_err[sel].mean()),
                "r_err_deg_per_100m": float(100.0 * np.degrees(r_err[sel].mean())),
                "n_segments": int(sel.sum()),
            })
    return KittiResult(
        t_err_pct=float(100.0 * t_err.mean()),
        r_err_deg_per_m=float(np.degrees(r_err.mean())),
        per_length=per_length,
        n_segments=int(length_m.size),
    )


# --------------------------------------------------------------------------------------------
# ATE / RPE / NEES
# --------------------------------------------------------------------------------------------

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


def nees(errors: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """Normalised estimation error squared ``e_i^T C_i^-1 e_i``.

    Args:
        errors: (N, d) errors.
        covs: (N, d, d) symmetric positive-definite covariances, same component order.

    Returns:
        (N,) NEES values (chi-square with d degrees of freedom if the covariances are right).
    """
    e = np.asarray(errors, dtype=np.float64)
    C = np.asarray(covs, dtype=np.float64)
    if e.ndim != 2 or C.shape != (e.shape[0], e.shape[1], e.shape[1]):
        raise ValueError(f"nees: expected errors (N, d) and covs (N, d, d), got {e.shape} and {C.shape}")
    try:
        x = np.linalg.solve(C, e[..., None])[..., 0]
    except np.linalg.LinAlgError as err:
        raise ValueError("nees: a covariance matrix is singular") from err
    return np.einsum("ni,ni->n", e, x)


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------

def load_ground_truth(sequence_dir: str | Path, dim: int = 3) -> Trajectory:
    """Ground truth of a Boreas sequence folder, loaded the pyboreas way.

    * ``dim=3``: ``applanix/lidar_poses.csv`` mapped to the Applanix frame,
      ``T_enu_applanix = T_enu_lidar @ inv(T_applanix_lidar)`` (``calib/T_applanix_lidar.txt``),
      cropped to the camera time span (``applanix/camera_poses.csv`` first..last stamp,
      inclusive; no crop if that file is absent). A folder without lidar poses but with radar
      poses falls back to ``T_enu_radar @ inv(T_applanix_radar)`` (from
      :func:`hybrid.data.calib.read_calibration`; same crop), e.g. for simulated sequences.
    * ``dim=2``: ``applanix/radar_poses.csv`` as is (radar frame, identity calibration, no crop),
      as pyboreas' radar-odometry evaluation does.

    Raises:
        DataError: missing pose files (and the errors of the pose/calibration readers).
    """
    seq = Path(sequence_dir)
    lidar_csv, radar_csv = seq / "applanix/lidar_poses.csv", seq / "applanix/radar_poses.csv"
    camera_csv = seq / "applanix/camera_poses.csv"
    if dim == 2:
        if not radar_csv.is_file():
            raise DataError(f"{radar_csv}: radar poses needed for the 2D ground truth not found")
        table = read_pose_csv(radar_csv)
        return Trajectory(table.t_us, table.T_enu_sensor)
    if dim != 3:
        raise ValueError(f"load_ground_truth: dim must be 2 or 3, got {dim}")
    if lidar_csv.is_file():
        table = read_pose_csv(lidar_csv)
        calib_txt = seq / "calib/T_applanix_lidar.txt"
        T_applanix_sensor = check_rigid(read_matrix(calib_txt, (4, 4)), str(calib_txt))
    elif radar_csv.is_file():
        table = read_pose_csv(radar_csv)
        T_applanix_sensor = read_calibration(seq / "calib").T_applanix_radar
    else:
        raise DataError(
            f"{seq}: no applanix/lidar_poses.csv or applanix/radar_poses.csv for the ground truth")
    traj = Trajectory(table.t_us, table.T_enu_sensor @ inverse(T_applanix_sensor))
    if camera_csv.is_file():
        cam = read_pose_csv(camera_csv)
        keep = (traj.t_us >= cam.t_us[0]) & (traj.t_us <= cam.t_us[-1])
        if not np.any(keep):
            raise SyncError(f"{seq}: ground-truth poses do not overlap the camera time span")
        traj = traj[keep]
    return traj


def evaluate_prediction_file(pred_path: str | Path, sequence_dir: str | Path, dim: int = 3) -> KittiResult:
    """KITTI metric of a pyboreas odometry file against a Boreas sequence folder's ground truth."""
    pred = read_boreas_odometry(pred_path)
    return kitti_metrics(load_ground_truth(sequence_dir, dim), pred, dim=dim)
