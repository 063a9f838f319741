"""The result record of one predicted trajectory: its drift under each Boreas protocol whose
ground truth the sequence has, its ATE and further statistics; what metrics.json, the printed
tables and the written trajectory files are made from.

The definitions live one per file: the protocols and their ground truth in ``protocols.py``,
the KITTI drift in ``kitti.py``, the association, ATE and RPE in ``trajectory_errors.py``, NEES
and coverage in ``nees.py``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from hybrid.errors import DataError
from hybrid.kitti import KittiResult, has_kitti_segments, kitti_metrics
from hybrid.protocols import (PROTOCOL_SETTINGS, Protocol, as_protocol, flatten_2d, has_ground_truth,
                              in_protocol_frame, load_ground_truth)
from hybrid.trajectory import Trajectory, read_frame, read_trajectory, write_trajectory_files
from hybrid.trajectory_errors import AteResult, ate, associate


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
