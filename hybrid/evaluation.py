"""Ground truth beside the engine's estimates (evaluation only; the engine never reads it).

The commands compare trajectories in the ground truth's world: :func:`ground_truth_trajectory`
at the states' stamps, :func:`anchor_to_ground_truth` (run-sequence: the replay's runs moved
rigidly onto the true first pose) and :func:`smooth` (evaluate: a sequence's relative poses,
from a network, a cache or a classical baseline, through the engine's batch smoothing path
:func:`hybrid.engine.smoothing.smooth_measurements`, then anchored the same way).
All trajectories are in the radar frame at the radar stamps.
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import numpy as np

from graphs.config import GraphConfig, SolverKind
from graphs.types import GnssFix, SmootherResult
from hybrid.constants import GRAVITY_MPS2
from hybrid.data.config import DataConfig
from hybrid.data.sequence import BoreasSequence
from hybrid.engine.inference import compose_open_loop
from hybrid.engine.initial_pose import gnss_start_graph, initial_pose
from hybrid.engine.replay import SequenceEstimate
from hybrid.engine.smoothing import (GnssOptions, body_measurements, fixes_in_span, gnss_fixes,
                                     imu_samples, move_result, sequence_graph_config,
                                     smooth_measurements, state_stamps)
from hybrid.engine.sources import RelativePoses
from hybrid.geometry import inverse
from hybrid.trajectory import Trajectory

log = logging.getLogger(__name__)


def ground_truth_trajectory(sequence: BoreasSequence, t_us: np.ndarray,
                            pose_frame: str = "radar") -> Trajectory:
    """Ground truth at radar stamps ``t_us`` from ``applanix/radar_poses.csv`` (interpolated).

    ``pose_frame="applanix"`` maps it to the body frame: ``T_enu_b = T_enu_r @ inv(T_b_r)``.
    """
    T_enu_radar = sequence.poses("radar").interpolate(np.asarray(t_us, dtype=np.int64))
    if pose_frame == "applanix":
        T_enu_radar = T_enu_radar @ np.linalg.inv(sequence.calib.T_applanix_radar)
    return Trajectory(t_us=np.asarray(t_us, dtype=np.int64), T_world_sensor=T_enu_radar)


def anchor_to_ground_truth(est: SequenceEstimate, T_gt_b0: np.ndarray) -> SequenceEstimate:
    """The open loop and the runs without GNSS moved rigidly into the ground truth's world,
    ``A = T_gt_b0 inv(T_w_b0)`` (their first given pose onto the true one); a GNSS run is
    already in ENU and stays."""
    A = T_gt_b0 @ np.linalg.inv(est.replay.T_w_b0)
    runs = {}
    for name, r in est.runs.items():
        if r.gnss_fixes:
            runs[name] = r
            continue
        B = T_gt_b0 @ np.linalg.inv(r.T_w_b0)
        runs[name] = dataclasses.replace(
            r, result=move_result(r.result, B),
            trajectory=Trajectory(t_us=r.trajectory.t_us, T_world_sensor=B @ r.trajectory.T_world_sensor))
    ol = Trajectory(t_us=est.open_loop.t_us, T_world_sensor=A @ est.open_loop.T_world_sensor)
    return SequenceEstimate(est.replay, ol, runs)


def truth_and_open_loop(sequence: BoreasSequence, rel: RelativePoses, T_w_b0: np.ndarray | None = None
                        ) -> tuple[Trajectory | None, Trajectory]:
    """Ground truth at the states' stamps (None without ``applanix/radar_poses.csv``), and the
    relative poses composed from ``T_w_b0`` (default identity; the open-loop trajectory, radar
    frame) moved rigidly into the ground truth's world when there is one."""
    T_b_r = sequence.calib.T_applanix_radar
    T_w_b0 = np.eye(4) if T_w_b0 is None else T_w_b0
    open_loop = compose_open_loop(rel.frames, rel.pose, T_w_0=T_w_b0 @ T_b_r)
    if not sequence.has_poses("radar"):
        return None, open_loop
    gt = ground_truth_trajectory(sequence, state_stamps(rel.frames), "radar")
    A = gt.T_world_sensor[0] @ inverse(T_b_r) @ inverse(T_w_b0)
    return gt, Trajectory(t_us=open_loop.t_us, T_world_sensor=A @ open_loop.T_world_sensor)


@dataclass
class SmoothingOutput:
    """Everything a run produces, in the radar frame at the radar stamps (in the ground truth's
    world where there is one)."""

    ground_truth: Trajectory | None  # None without ground-truth poses
    open_loop: Trajectory
    smoothed: Trajectory
    smoothed_result: SmootherResult  # body frame, with marginals [rot, trans]
    graph_seconds: float
    gnss_fixes: list[GnssFix]  # the fixes inside the states' span (those the graph can attach)


def smooth(sequence: BoreasSequence, rel: RelativePoses, data_cfg: DataConfig,
           graph_cfg: GraphConfig, mode: str = "batch", gnss: GnssOptions | None = None,
           use_imu: bool = True, initial: str | None = None) -> SmoothingOutput:
    """Open-loop composition and factor-graph smoothing of one sequence's relative poses (the
    engine's outputs, cached ones, the classical baselines, the perturbed-ground-truth source),
    through :func:`hybrid.engine.smoothing.smooth_measurements` as run-sequence smooths.

    The first pose is ``initial`` (:func:`hybrid.engine.initial_pose.initial_pose`; identity
    by default, the first GNSS fix with GNSS). Where ground truth exists, the result is moved
    rigidly into its world (a GNSS run is in ENU already).
    """
    frames = rel.frames
    stamps = state_stamps(frames)
    T_b_r = sequence.calib.T_applanix_radar
    meas = body_measurements(rel, sequence, data_cfg)
    imu, gravity = imu_samples(sequence) if use_imu else (None, GRAVITY_MPS2)
    fixes = gnss_fixes(sequence, gnss) if gnss is not None else []
    cfg = sequence_graph_config(graph_cfg, sequence, gnss is not None and not gnss.derive)
    start = initial or ("gnss" if fixes else None)
    T_w_b0 = initial_pose(start, fixes, cfg.gnss_lever_arm_m)
    if fixes and start == "gnss":
        cfg = gnss_start_graph(cfg, fixes)
    n_gaps = len(stamps) - 1 - len(frames)
    if n_gaps:
        log.warning("%s: %d radar interval(s) without a network relative pose: propagated with "
                    "the IMU only", sequence.name, n_gaps)
    result, graph_seconds = smooth_measurements(sequence.name, stamps, meas, imu, fixes, T_w_b0,
                                                cfg, gravity, SolverKind(mode))
    gt, open_loop = truth_and_open_loop(sequence, rel, T_w_b0)
    used = fixes_in_span(fixes, stamps)
    if gt is not None and not used:
        result = move_result(result, gt.T_world_sensor[0] @ inverse(T_b_r) @ inverse(T_w_b0))
    smoothed = Trajectory(t_us=result.t_us, T_world_sensor=result.T_w_b @ T_b_r)
    return SmoothingOutput(ground_truth=gt, open_loop=open_loop, smoothed=smoothed,
                           smoothed_result=result, graph_seconds=graph_seconds, gnss_fixes=used)
