"""KITTI drift, the one definition (pyboreas ``utils/odometry.py``).

For ground-truth poses ``G_k`` and predicted poses ``P_k`` (``T_world_sensor``, matched by
stamp: :func:`hybrid.trajectory_errors.associate`) and the path distance ``d_k`` along the
ground truth: for every ``step``-th first frame ``f`` and every length ``L`` in 100, 200, ...,
800 m, the last frame ``l`` is the first with ``d_l > d_f + L`` (strictly; segments running past
the end are skipped), and::

    E      = inv(inv(P_f) @ P_l) @ (inv(G_f) @ G_l)
    t_err  = |trans(E)| / L          r_err = acos(clip((trace(R_E) - 1) / 2, -1, 1)) / L

(pyboreas composes ``inv(E)``: same angle, same translation norm). ``t_err`` [%] and ``r_err``
[deg/m] average all segments of a sequence; several sequences average their sequence means.
The drift is defined when at least one segment exists, i.e. when the ground-truth path is
longer than 100 m (strictly). The rotation angle needs no wrapping: ``acos`` is in [0, pi].
The step between first frames is the protocol's (``hybrid.protocols``: 4 in 2D, 10 in 3D).

Real pyboreas fixture (``tests/test_metrics.py``): ``shared/boreas-demo/pred/3d/
boreas-2021-08-05-13-34.txt`` under ``"3d"`` gives 1.10937 % and 0.0044210 deg/m (reference
1.1094 % / 0.00442 deg/m); ``tests/fixtures/pyboreas_values.json`` holds the values pyboreas
itself computes on this fixture and on a simulated run (``benchmarks/pyboreas_fixture.py``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hybrid.constants import KITTI_LENGTHS_M
from hybrid.errors import DataError
from hybrid.geometry import inverse, rotation_angle
from hybrid.protocols import Protocol, as_protocol, flatten_2d
from hybrid.trajectory import Trajectory
from hybrid.trajectory_errors import associate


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
