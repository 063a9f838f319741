"""Odometry metrics, one definition each: the Boreas devkit's two KITTI protocols, ATE, RPE, NEES.

The two odometry protocols of the Boreas devkit (pyboreas ``eval/odometry.py``), by name
----------------------------------------------------------------------------------------
* ``"2d"`` (:attr:`Protocol.RADAR_2D`, the radar leaderboard's): radar frame at the stamps of
  ``applanix/radar_poses.csv``, segments every 4 frames (4 Hz: 1 s). The ground truth is
  flattened as pyboreas loads it (z = 0; Boreas roll and pitch rounded to the nearest multiple
  of pi). pyboreas leaves the prediction as it is: a planar radar method's output is planar
  already, but a trajectory with true roll and pitch then scores 0.65-1.5 % against itself. The
  project's 2D prediction is therefore flattened the same way (as radar leaderboard entries are),
  here and in the files written for the protocol; flattening is idempotent.
* ``"3d"`` (:attr:`Protocol.APPLANIX_3D`): Applanix frame at the stamps of
  ``applanix/lidar_poses.csv``, ``T_enu_applanix = T_enu_lidar @ inv(T_applanix_lidar)``,
  cropped as pyboreas does to the camera span (first lidar stamp >= the first camera stamp, up
  to, excluding, the first lidar stamp >= the last camera stamp), segments every 10 frames.

KITTI drift (the one definition; pyboreas ``utils/odometry.py``)
-------------------------------------------------------------------
For ground-truth poses ``G_k`` and predicted poses ``P_k`` (``T_world_sensor``, matched by
stamp) and the path distance ``d_k`` along the ground truth: for every ``step``-th first frame
``f`` and every length ``L`` in 100, 200, ..., 800 m, the last frame ``l`` is the first with
``d_l > d_f + L`` (strictly; segments running past the end are skipped), and::

    E      = inv(inv(P_f) @ P_l) @ (inv(G_f) @ G_l)
    t_err  = |trans(E)| / L          r_err = acos(clip((trace(R_E) - 1) / 2, -1, 1)) / L

(pyboreas composes ``inv(E)``: same angle, same translation norm). ``t_err`` [%] and ``r_err``
[deg/m] average all segments of a sequence; several sequences average their sequence means.
The drift is defined when at least one segment exists, i.e. when the ground-truth path is
longer than 100 m (strictly). The rotation angle needs no wrapping: ``acos`` is in [0, pi].

Real pyboreas fixture (``tests/test_metrics.py``): ``shared/boreas-demo/pred/3d/
boreas-2021-08-05-13-34.txt`` under ``"3d"`` gives 1.10937 % and 0.0044210 deg/m (reference
1.1094 % / 0.00442 deg/m); ``tests/fixtures/pyboreas_values.json`` holds the values pyboreas
itself computes on this fixture and on a simulated run (``benchmarks/pyboreas_fixture.py``).

Association of prediction and ground truth
------------------------------------------
The ground-truth stamps are the reference. A ground-truth stamp present in the prediction uses
that prediction pose exactly; otherwise the prediction is interpolated there (linear translation,
geodesic rotation). Ground-truth stamps outside the prediction's time span are dropped (no
extrapolation); fewer than 2 matched poses is a :class:`~hybrid.errors.SyncError`.

ATE, RPE and consistency
------------------------
ATE: RMSE of position errors after aligning the prediction to the ground truth with the SE(3)
(rotation + translation, *no scale*) Umeyama/Kabsch least-squares fit over all matched positions
(``evo_ape tum gt.tum pred.tum -a``); also reported without optimisation, anchored so that the
first predicted pose equals the first ground-truth pose. RPE at frame delta ``D``: for all ``k``,
``E_k = inv(inv(G_k) G_{k+D}) @ (inv(P_k) P_{k+D})``; RMSE of ``|trans(E_k)|`` [m] and of its
rotation angle [deg]. NEES ``e^T C^-1 e`` (its mean is the dimension for right covariances) and
coverage, the fraction of error components inside 1 sigma / 2 sigma (0.683 / 0.954).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hybrid.constants import KITTI_LENGTHS_M
from hybrid.data.fileio import as_path
from hybrid.data.calib import check_rigid, read_calibration, read_matrix
from hybrid.data.poses import read_pose_csv
from hybrid.errors import DataError, SyncError
from hybrid.geometry import (boreas_angles, boreas_rotation, interpolate_poses, inverse, make_pose,
                             rotation_angle)
from hybrid.trajectory import Trajectory, read_frame, read_trajectory, write_trajectory_files


class Protocol(str, Enum):
    """The Boreas devkit's odometry protocols (module docstring)."""

    RADAR_2D = "2d"
    APPLANIX_3D = "3d"

    @property
    def frame(self) -> str:
        """The sensor frame the protocol evaluates (a :data:`hybrid.trajectory.FRAMES` name)."""
        return "radar" if self is Protocol.RADAR_2D else "applanix"

    @property
    def step(self) -> int:
        """Frames between segment starts: 1 s at the protocol's stamp rate."""
        return KITTI_STEP_2D if self is Protocol.RADAR_2D else KITTI_STEP_3D

    @property
    def key(self) -> str:
        """The protocol's key in metrics.json: ``kitti_2d`` / ``kitti_3d``."""
        return f"kitti_{self.value}"


KITTI_STEP_3D = 10  # first frame every 10 frames (10 Hz lidar: 1 s)
KITTI_STEP_2D = 4  # first frame every 4 frames (4 Hz radar: 1 s)


def as_protocol(value: Protocol | str | int) -> Protocol:
    """``"2d"``/``"3d"`` (or the devkit's ``dim`` 2/3) -> :class:`Protocol`."""
    if isinstance(value, Protocol):
        return value
    text = f"{value}d" if isinstance(value, int) else str(value).lower()
    try:
        return Protocol(text)
    except ValueError as err:
        raise ValueError(f"unknown odometry protocol {value!r}; expected '2d' or '3d'") from err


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


def kitti_metrics(traj_gt: Trajectory, traj_pred: Trajectory,
                  protocol: Protocol | str | int = Protocol.APPLANIX_3D) -> KittiResult:
    """KITTI drift of ``traj_pred`` against ``traj_gt`` under ``protocol`` (module docstring).

    Args:
        traj_gt: ground truth ``T_world_sensor`` in the protocol's frame at its stamps.
        traj_pred: prediction ``T_world_sensor`` of the same sensor frame; its world frame may
            differ from the ground truth's (the metric only uses relative poses).
        protocol: ``"2d"`` (both flattened; segments every 4 frames) or ``"3d"`` (every 10).

    Raises:
        ValueError: unknown protocol.
        SyncError: prediction and ground truth do not overlap.
        DataError: the ground truth is not longer than the shortest segment (100 m).
    """
    protocol = as_protocol(protocol)
    gt, pred = associate(traj_gt, traj_pred)
    G, P = gt.T_world_sensor, pred.T_world_sensor
    if protocol is Protocol.RADAR_2D:
        G, P = flatten_2d(G), flatten_2d(P)
    length_m, t_err, r_err = segment_errors(G, P, protocol.step)
    if length_m.size == 0:
        raise DataError(
            f"kitti_metrics: ground-truth path of {gt.path_length_m():.1f} m over {len(gt)} matched "
            f"poses is not longer than the shortest KITTI segment ({KITTI_LENGTHS_M[0]} m)"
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


def has_kitti_segments(traj_gt: Trajectory) -> bool:
    """Whether the KITTI drift is defined: a segment of 100 m exists (path longer than 100 m)."""
    return traj_gt.path_length_m() > float(KITTI_LENGTHS_M[0])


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

def consistency(errors: np.ndarray, covs: np.ndarray) -> dict[str, float]:
    """Mean NEES and 1 sigma / 2 sigma coverage of errors (N, d) against covariances (N, d, d).

    Returns:
        ``{"nees", "cov_1sigma", "cov_2sigma"}``: the mean of :func:`nees` (``d`` when the
        covariances are right) and the fractions of components with ``|e_i| <= 1 / 2 sigma_i``
        (Gaussian: 0.683 / 0.954); NaN for no errors.
    """
    e = np.asarray(errors, dtype=np.float64)
    if e.size == 0:
        return {"nees": float("nan"), "cov_1sigma": float("nan"), "cov_2sigma": float("nan")}
    C = np.asarray(covs, dtype=np.float64)
    z = np.abs(e) / np.sqrt(np.diagonal(C, axis1=1, axis2=2))
    return {"nees": float(np.mean(nees(e, C))), "cov_1sigma": float(np.mean(z <= 1.0)),
            "cov_2sigma": float(np.mean(z <= 2.0))}


# --------------------------------------------------------------------------------------------
# Ground truth of the protocols, and a prediction in a protocol's frame
# --------------------------------------------------------------------------------------------

def ground_truth_files(sequence_dir: str | Path, protocol: Protocol | str | int) -> list[Path]:
    """The pose files the protocol's ground truth is read from (some may be missing)."""
    seq, protocol = as_path(sequence_dir), as_protocol(protocol)
    if protocol is Protocol.RADAR_2D:
        return [seq / "applanix/radar_poses.csv"]
    return [seq / "applanix/lidar_poses.csv", seq / "calib/T_applanix_lidar.txt",
            seq / "applanix/camera_poses.csv"]


def has_ground_truth(sequence_dir: str | Path, protocol: Protocol | str | int) -> bool:
    """Whether the sequence folder holds the protocol's ground truth."""
    if as_protocol(protocol) is Protocol.APPLANIX_3D:
        seq = as_path(sequence_dir)
        return (seq / "applanix/lidar_poses.csv").is_file() or (seq / "applanix/radar_poses.csv").is_file()
    return all(f.is_file() for f in ground_truth_files(sequence_dir, protocol))


def load_ground_truth(sequence_dir: str | Path,
                      protocol: Protocol | str | int = Protocol.APPLANIX_3D) -> Trajectory:
    """Ground truth of a Boreas sequence folder under a protocol, loaded the pyboreas way.

    * ``"3d"``: ``applanix/lidar_poses.csv`` in the Applanix frame,
      ``T_enu_applanix = T_enu_lidar @ inv(T_applanix_lidar)`` (``calib/T_applanix_lidar.txt``),
      cropped to the camera span as pyboreas crops it: from the first lidar stamp >= the first
      ``applanix/camera_poses.csv`` stamp up to, excluding, the first lidar stamp >= its last
      (no crop without that file). A folder without lidar poses but with radar poses falls back
      to ``T_enu_radar @ inv(T_applanix_radar)`` (same crop).
    * ``"2d"``: ``applanix/radar_poses.csv`` flattened (:func:`flatten_2d`), radar frame, no crop.

    Raises:
        DataError: missing pose files (and the errors of the pose/calibration readers).
    """
    seq, protocol = as_path(sequence_dir), as_protocol(protocol)
    lidar_csv, radar_csv = seq / "applanix/lidar_poses.csv", seq / "applanix/radar_poses.csv"
    camera_csv = seq / "applanix/camera_poses.csv"
    if protocol is Protocol.RADAR_2D:
        if not radar_csv.is_file():
            raise DataError(f"{radar_csv}: radar poses needed for the 2d ground truth not found")
        table = read_pose_csv(radar_csv)
        return Trajectory(table.t_us, flatten_2d(table.T_enu_sensor))
    if lidar_csv.is_file():
        table = read_pose_csv(lidar_csv)
        calib_txt = seq / "calib/T_applanix_lidar.txt"
        T_applanix_sensor = check_rigid(read_matrix(calib_txt, (4, 4)), str(calib_txt))
    elif radar_csv.is_file():
        table = read_pose_csv(radar_csv)
        T_applanix_sensor = read_calibration(seq / "calib").T_applanix_radar
    else:
        raise DataError(
            f"{seq}: no applanix/lidar_poses.csv or applanix/radar_poses.csv for the 3d ground truth")
    traj = Trajectory(table.t_us, table.T_enu_sensor @ inverse(T_applanix_sensor))
    if camera_csv.is_file():
        cam = read_pose_csv(camera_csv)
        i0, i1 = np.searchsorted(traj.t_us, [cam.t_us[0], cam.t_us[-1]], side="left")
        if i1 - i0 < 2:
            raise SyncError(f"{seq}: fewer than 2 ground-truth poses inside the camera time span")
        traj = traj[int(i0):int(i1)]
    return traj


def in_protocol_frame(pred: Trajectory, pred_frame: str, protocol: Protocol | str | int,
                      T_applanix_radar: np.ndarray | None = None) -> Trajectory:
    """The prediction in the protocol's frame: as it is when already there; otherwise through the
    radar extrinsic, ``T_w_applanix = T_w_radar @ inv(T_applanix_radar)`` (radar -> ``"3d"``) or
    ``T_w_radar = T_w_applanix @ T_applanix_radar`` (applanix -> ``"2d"``).

    Raises:
        DataError: any other frame pair (or the radar extrinsic missing for the conversion).
    """
    protocol = as_protocol(protocol)
    if pred_frame == protocol.frame:
        return pred
    if T_applanix_radar is not None and {pred_frame, protocol.frame} == {"radar", "applanix"}:
        T_a_r = np.asarray(T_applanix_radar, dtype=np.float64)
        T_sensor_target = inverse(T_a_r) if pred_frame == "radar" else T_a_r
        return Trajectory(pred.t_us, pred.T_world_sensor @ T_sensor_target)
    raise DataError(f"a {pred_frame}-frame trajectory cannot be evaluated under protocol "
                    f"{protocol.value}, which needs the {protocol.frame} frame")


# --------------------------------------------------------------------------------------------
# The result record
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ProtocolResult:
    """One prediction under one protocol.

    Attributes:
        protocol: the protocol.
        kitti: the drift, ``None`` when the ground truth is not longer than 100 m.
        ground_truth, prediction: the matched trajectories the drift is computed on (protocol
            frame, ground-truth stamps inside the prediction span; 2D both flattened): what
            :meth:`OdometryResult.write_trajectories` writes, so that pyboreas and ``hybrid
            metrics`` see exactly these poses.
    """

    protocol: Protocol
    kitti: KittiResult | None
    ground_truth: Trajectory
    prediction: Trajectory

    def to_dict(self) -> dict[str, Any]:
        """``{protocol, frame, n_poses, t_err_pct, r_err_deg_per_m, r_err_deg_per_100m,
        n_segments, per_length}`` (drift values ``None`` when undefined)."""
        out: dict[str, Any] = {"protocol": self.protocol.value, "frame": self.protocol.frame,
                               "n_poses": len(self.ground_truth)}
        if self.kitti is None:
            out.update(t_err_pct=None, r_err_deg_per_m=None, r_err_deg_per_100m=None,
                       n_segments=0, per_length=[])
        else:
            out.update(self.kitti.to_dict(), n_segments=self.kitti.n_segments)
        return out


def evaluate_protocol(pred: Trajectory, gt: Trajectory, protocol: Protocol | str | int
                      ) -> ProtocolResult:
    """Match ``pred`` (already in the protocol's frame) to the protocol ground truth ``gt``
    (:func:`load_ground_truth`) and compute the drift (flattening the 2D prediction)."""
    protocol = as_protocol(protocol)
    gt_m, pred_m = associate(gt, pred)
    if protocol is Protocol.RADAR_2D:
        pred_m = Trajectory(pred_m.t_us, flatten_2d(pred_m.T_world_sensor))
    kitti = kitti_metrics(gt_m, pred_m, protocol) if has_kitti_segments(gt_m) else None
    return ProtocolResult(protocol, kitti, gt_m, pred_m)


HEADLINE = Protocol.RADAR_2D  # the protocol whose drift metrics.json also states at the top level


@dataclass(frozen=True)
class OdometryResult:
    """Everything known about one predicted trajectory: what printing, saving and plotting take.

    Attributes:
        name: the trajectory's name (``open_loop``, ``smoothed``, ...): its file names.
        frame: the frame of ``prediction``.
        prediction: the trajectory as estimated (all stamps, full SE(3)).
        ground_truth: the ground truth at ``prediction``'s stamps and frame, or ``None``.
        protocols: the result under each protocol whose ground truth the sequence has.
        ate: ATE of ``prediction`` against ``ground_truth``, or ``None``.
        stats: further statistics (NEES, coverage, timings) by name, JSON-ready.
        settings: how the numbers were made (sequence, protocol definitions), JSON-ready.
    """

    name: str
    frame: str
    prediction: Trajectory
    ground_truth: Trajectory | None = None
    protocols: Mapping[Protocol, ProtocolResult] = field(default_factory=dict)
    ate: AteResult | None = None
    stats: Mapping[str, Any] = field(default_factory=dict)
    settings: Mapping[str, Any] = field(default_factory=dict)

    def kitti(self, protocol: Protocol | str | int) -> KittiResult | None:
        """The drift under ``protocol`` (``None``: no ground truth for it, or under 100 m)."""
        res = self.protocols.get(as_protocol(protocol))
        return None if res is None else res.kitti

    def to_dict(self) -> dict[str, Any]:
        """The metrics.json entry of this trajectory.

        ``kitti_2d`` / ``kitti_3d``: :meth:`ProtocolResult.to_dict` (``None`` without that
        ground truth); ``t_err_pct``, ``r_err_deg_per_m``, ``r_err_deg_per_100m``, ``per_length``:
        the :data:`HEADLINE` protocol's; ``ate_m``, ``ate_anchored_m``; then :attr:`stats`.
        """
        out: dict[str, Any] = {}
        for protocol in Protocol:
            res = self.protocols.get(protocol)
            out[protocol.key] = None if res is None else res.to_dict()
        head = out[HEADLINE.key] or {}
        for key in ("t_err_pct", "r_err_deg_per_m", "r_err_deg_per_100m"):
            out[key] = head.get(key)
        out["per_length"] = head.get("per_length", [])
        out["ate_m"] = None if self.ate is None else self.ate.rmse_m
        out["ate_anchored_m"] = None if self.ate is None else self.ate.rmse_anchored_m
        out.update(self.stats)
        return out

    def with_stats(self, **stats: Any) -> OdometryResult:
        """A copy with ``stats`` added."""
        return OdometryResult(self.name, self.frame, self.prediction, self.ground_truth,
                              self.protocols, self.ate, {**self.stats, **stats}, self.settings)

    def write_trajectories(self, directory: str | Path) -> list[Path]:
        """Write the prediction and, under ``gt/`` with the same file name, its ground truth:
        ``<name>_<frame>.{txt,tum}`` as estimated, and ``kitti_2d/`` / ``kitti_3d/`` the
        poses each protocol scored (so ``evo_ape tum gt/X.tum X.tum -a`` prints :attr:`ate`,
        and pyboreas or ``hybrid metrics`` on the protocol files print the drift)."""
        directory = Path(directory)
        files = write_trajectory_files(directory, self.name, self.prediction, self.frame)
        if self.ground_truth is not None:
            files += write_trajectory_files(directory / "gt", self.name, self.ground_truth, self.frame)
        for protocol, res in self.protocols.items():
            sub = directory / protocol.key
            files += write_trajectory_files(sub, self.name, res.prediction, protocol.frame)
            files += write_trajectory_files(sub / "gt", self.name, res.ground_truth, protocol.frame)
        return files


def evaluate_trajectory(name: str, prediction: Trajectory, sequence_dir: str | Path,
                        T_applanix_radar: np.ndarray, ground_truth: Trajectory | None = None,
                        frame: str = "radar", stats: Mapping[str, Any] | None = None
                        ) -> OdometryResult:
    """Evaluate one predicted trajectory of a sequence under both protocols, and its ATE.

    Args:
        name: trajectory name (file names, metrics.json key).
        prediction: ``T_world_sensor`` in ``frame`` (the pipeline's: radar frame, radar stamps).
        sequence_dir: the Boreas sequence folder (its pose files are the ground truth).
        T_applanix_radar: (4, 4) radar extrinsic, for the ``"3d"`` protocol.
        ground_truth: the ground truth at the prediction's stamps and frame (for ATE), if any.
        frame: the frame of ``prediction`` and ``ground_truth``.
        stats: further statistics to carry (NEES, coverage, ...).

    A protocol whose ground-truth files the sequence lacks is left out (no error).
    """
    protocols: dict[Protocol, ProtocolResult] = {}
    for protocol in Protocol:
        if not has_ground_truth(sequence_dir, protocol):
            continue
        gt = load_ground_truth(sequence_dir, protocol)
        pred = in_protocol_frame(prediction, frame, protocol, T_applanix_radar)
        protocols[protocol] = evaluate_protocol(pred, gt, protocol)
    ate_res = ate(ground_truth, prediction) if ground_truth is not None else None
    settings = {"sequence": str(sequence_dir), "frame": frame,
                "protocols": {p.key: PROTOCOL_SETTINGS[p] for p in protocols}}
    return OdometryResult(name, frame, prediction, ground_truth, protocols, ate_res,
                          dict(stats or {}), settings)


PROTOCOL_SETTINGS = {
    Protocol.RADAR_2D: "radar frame at applanix/radar_poses.csv stamps, ground truth and "
                       "prediction flattened to SE(2), segments every 4 frames",
    Protocol.APPLANIX_3D: "Applanix frame at applanix/lidar_poses.csv stamps inside the camera "
                          "span, segments every 10 frames",
}


def evaluate_prediction_file(pred_path: str | Path, sequence_dir: str | Path,
                             protocol: Protocol | str | int | None = None,
                             frame: str | None = None) -> ProtocolResult:
    """KITTI drift of a trajectory file (Boreas odometry, or ``.tum``) against a sequence folder.

    The file's frame is what it declares (:func:`hybrid.trajectory.read_frame`) or ``frame``;
    the protocol is ``protocol`` or the one of that frame (radar: ``"2d"``, applanix: ``"3d"``).

    Raises:
        DataError: ``frame`` contradicts the file; the file's frame is not the protocol's; no
            frame and no protocol given; and the reader and metric errors.
    """
    declared = read_frame(pred_path)
    if frame is not None and declared is not None and frame != declared:
        raise DataError(f"{pred_path}: the file says frame {declared!r}, --frame says {frame!r}")
    frame = frame or declared
    if protocol is None:
        by_frame = {p.frame: p for p in Protocol}
        if frame is None:
            raise DataError(f"{pred_path}: the file declares no frame; pass --frame "
                            f"({'/'.join(by_frame)}) or --protocol (2d/3d)")
        if frame not in by_frame:
            raise DataError(f"{pred_path}: no odometry protocol evaluates the {frame} frame "
                            "(2d: radar, 3d: applanix)")
        protocol = by_frame[frame]
    protocol = as_protocol(protocol)
    if frame is not None and frame != protocol.frame:
        raise DataError(f"{pred_path}: trajectory in the {frame} frame, but protocol "
                        f"{protocol.value} compares the {protocol.frame} frame")
    return evaluate_protocol(read_trajectory(pred_path), load_ground_truth(sequence_dir, protocol),
                             protocol)
