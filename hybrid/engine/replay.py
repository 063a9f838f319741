"""Replay a recorded sequence through the estimation engine (:class:`hybrid.engine.estimator.Estimator`).

``hybrid run-sequence`` and ``hybrid evaluate`` run a network this way, as a live system would
receive the sensors: every IMU sample, radar scan, camera image (and GNSS fix) of the sequence
is pushed in time order (ties: IMU, GNSS, radar, camera), so the frame assembly (camera choice,
gap rules, network-state resets), the network step, the bridge and the graph update are the
streaming ones. Ground truth is never read here: the first pose is the caller's ``T_w_b0``
(:func:`hybrid.engine.initial_pose.initial_pose`).

The incremental (ISAM2) trajectory is the engine's own; the batch trajectory is the
Levenberg-Marquardt smoother over the same measurements
(:func:`hybrid.engine.smoothing.smooth_measurements`, the batch path evaluate uses too).

An unreadable radar scan or camera image is skipped, as a live system would lose the message:
a lost scan is a dropped scan (the interval is propagated with the IMU), a lost image leaves
its stamps camera-invalid.
"""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import numpy as np
import torch

from graphs.config import GraphConfig
from graphs.types import GnssFix, RelativePoseMeasurement, SmootherResult
from hybrid.bridge import network_to_measurement
from hybrid.data.frames import build_frames
from hybrid.data.sequence import BoreasSequence
from hybrid.engine.estimator import Estimator, EstimatorOptions, PoseEstimate
from hybrid.engine.front_end import FrontEnd
from hybrid.engine.inference import compose_open_loop
from hybrid.engine.initial_pose import gnss_start_graph, initial_pose
from hybrid.engine.smoothing import (GnssOptions, gnss_fixes, imu_samples, pose_frame_extrinsic,
                                     sequence_graph_config, smooth_measurements)
from hybrid.engine.sources import RelativePoses
from hybrid.engine.stream import run_messages
from hybrid.errors import ConfigError, DataError
from hybrid.progress import Progress
from hybrid.sources.boreas import BoreasSource
from hybrid.trajectory import Trajectory

log = logging.getLogger(__name__)

# Torch CPU threads for the replay's per-frame network steps. One frame is a small batch: with 2
# threads the step spends its time synchronising (benchmarks/bench_replay.py, 216 frames of the
# main job's drive on the shared 2-core machine: 2478 ms/frame with 2 threads, 595 with 1; the
# batched path with 2 threads 582).
REPLAY_CPU_THREADS = 1

@dataclass(frozen=True)
class Replay:
    """What the engine produced over one sequence.

    Attributes:
        sequence: the sequence's name.
        T_w_b0: (4, 4) the body pose given for the first state (defines the world frame ``w``).
        estimates: one :class:`PoseEstimate` per state, in order (filtered estimates).
        segments: the engine's ISAM2 results (body frame, marginals ``[rot, trans]``), one per
            graph segment (more than one only after a radar + IMU outage).
        measurements: the network's relative poses as body-frame graph measurements.
        rel: the same network outputs per frame (network order), with the reader's frames of
            those stamps (targets where ground truth exists), ``[camera_valid, radar_valid]``
            flags and attention masks.
        network_seconds, graph_seconds: time in the network steps and the graph updates.
    """

    sequence: str
    T_w_b0: np.ndarray
    estimates: list[PoseEstimate]
    segments: list[SmootherResult]
    measurements: list[RelativePoseMeasurement]
    rel: RelativePoses
    network_seconds: float
    graph_seconds: float

    @property
    def state_t_us(self) -> np.ndarray:
        return np.array([e.t_us for e in self.estimates], dtype=np.int64)

    def smoothed(self) -> SmootherResult:
        """The incremental trajectory: every segment's full-ISAM2 estimate, concatenated."""
        segs = self.segments
        return SmootherResult(*(np.concatenate([getattr(r, f) for r in segs])
                                for f in ("t_us", "T_w_b", "vel_w", "bias", "cov_rot_trans")))


def replay_sequence(seq: BoreasSequence, model, cfg, T_w_b0: np.ndarray,
                    gnss_fixes: list[GnssFix] = (), graph_cfg: GraphConfig | None = None,
                    device="cpu", progress: bool = False,
                    network_outputs: RelativePoses | None = None,
                    front_end: FrontEnd | None = None) -> Replay:
    """Push every message of ``seq`` (:class:`hybrid.sources.boreas.BoreasSource`) into an
    :class:`Estimator` running ``front_end`` (default: the network ``model``'s step).

    Args:
        seq: the recording (ground truth not needed).
        model, cfg: the network (None with ``front_end``) and the :class:`hybrid.config.Config`.
        T_w_b0: (4, 4) body pose of the first state.
        gnss_fixes: fixes to attach (empty: no GNSS).
        graph_cfg: graph settings (default ``cfg.graph``; the solver is always ISAM2 here).
        network_outputs: the relative poses of an earlier replay of ``seq`` with the same front
            end: reused instead of running it again (only the graph differs).
        front_end: a :class:`hybrid.engine.front_end.FrontEnd` (``hybrid.front_ends``).
    Raises:
        DataError: no frame could be estimated; GraphError: the graph failed.
    """
    imu = seq.imu_body()
    if graph_cfg is not None:
        cfg = dataclasses.replace(cfg, graph=graph_cfg)
    opts = EstimatorOptions(use_gnss=bool(gnss_fixes), imu_gravity_included=imu.gravity_included,
                            gnss_lever_arm_m=tuple(cfg.graph.gnss_lever_arm_m))
    recorded = None
    if network_outputs is not None:
        r = network_outputs
        recorded = {(f.t0_us, f.t1_us): (r.pose[i], r.cov[i], bool(r.flags[i, 0] > 0.5),
                                         {k: m[i] for k, m in r.masks.items()})
                    for i, f in enumerate(r.frames)}
    est = Estimator(None, seq.calib, T_w_b0, model=model, config=cfg, device=device, options=opts,
                    network_outputs=recorded, front_end=front_end)
    source = BoreasSource(seq, list(gnss_fixes), camera=est.front_end.uses_camera)
    threads = torch.get_num_threads()
    if torch.device(device).type == "cpu":
        torch.set_num_threads(REPLAY_CPU_THREADS)
    try:
        with Progress(max(len(seq.radar_stamps_us) - 1, 0), f"engine {seq.name}",
                      progress) as bar:
            out = run_messages(est, source, lambda got: bar.advance(sum(e.used_radar for e in got)))
    finally:
        torch.set_num_threads(threads)
    net = [e for e in out if e.used_radar]
    if not net:
        n_scans = len(seq.radar_stamps_us)
        if n_scans - source.radar_skipped < 2:
            raise DataError(f"{seq.root}: {source.radar_skipped} of {n_scans} radar scans unusable "
                            "(blank or unreadable): no estimation frame")
        raise DataError(f"{seq.root}: no estimation frame (need >= 2 radar scans with IMU)")
    by_stamps = {(f.t0_us, f.t1_us): f for f in build_frames(seq, cfg.data)}
    frames = []
    # The frame of each network estimate starts at the previous state's stamp.
    stamps = [e.t_us for e in out]
    for n, e in enumerate(out):
        if not e.used_radar:
            continue
        t0, t1 = stamps[n - 1], e.t_us
        f = by_stamps.get((t0, t1))
        if f is None:
            raise DataError(f"{seq.name}: the engine's frame [{t0}, {t1}] us is not a reader frame "
                            "(the assembly rules disagree)")
        frames.append(f)
    T_b_pose = pose_frame_extrinsic(seq.calib, cfg.data)
    pose = np.stack([e.rel_pose_radar for e in net])
    cov = np.stack([e.rel_cov_t_rpy_radar for e in net])
    flags = np.array([[e.used_camera, True] for e in net], dtype=np.float32)
    names = net[0].rel_masks.keys() if net[0].rel_masks else ()
    masks = {k: np.stack([e.rel_masks[k] for e in net]) for k in names}
    radar_yaw = np.array([e.radar_yaw for e in net], dtype=bool)
    rel = RelativePoses(frames=frames, pose=pose, cov=cov, masks=masks, flags=flags,
                        radar_yaw=radar_yaw if radar_yaw.any() else None, **est.front_end.measures)
    meas = [network_to_measurement(p, c, T_b_pose, f.t0_us, f.t1_us, **rel.measures_of(k))
            for k, (p, c, f) in enumerate(zip(pose, cov, frames))]
    return Replay(sequence=seq.name, T_w_b0=np.asarray(T_w_b0, float), estimates=out,
                  segments=est.segments(), measurements=meas,
                  rel=rel,
                  network_seconds=float(sum(e.network_s for e in out)),
                  graph_seconds=float(sum(e.graph_s for e in out)))


@dataclass(frozen=True)
class RunEstimate:
    """One smoothed trajectory of a sequence.

    Attributes:
        result: the smoother's states (body frame ``b``, world ``w``, marginals ``[rot, trans]``).
        trajectory: the same poses in the radar frame, ``T_w_radar`` at the radar stamps.
        T_w_b0: (4, 4) the first state's given pose; gnss_fixes: the fixes attached.
        graph_seconds: time spent in the graph.
    """

    result: SmootherResult
    trajectory: Trajectory
    T_w_b0: np.ndarray
    gnss_fixes: list[GnssFix]
    graph_seconds: float


@dataclass(frozen=True)
class SequenceEstimate:
    """The engine's output for one sequence: the network replay, its open loop (radar frame,
    composed from ``replay.T_w_b0``) and the smoothed runs (``smoothed``, ``smoothed_gnss``)."""

    replay: Replay
    open_loop: Trajectory
    runs: dict[str, RunEstimate]


def estimate_sequence(seq: BoreasSequence, model, cfg, mode: str = "batch", use_gnss: bool = False,
                      initial: str | None = None, device="cpu", progress: bool = False,
                      gnss_options=None, front_end: FrontEnd | None = None) -> SequenceEstimate:
    """Replay ``seq`` through the engine and smooth it (``mode`` batch: LM over the replay's
    measurements; incremental: the engine's own ISAM2), without and (``use_gnss``) with GNSS.
    ``front_end``: as :func:`replay_sequence` (default: the network ``model``'s step).

    The first pose is ``initial`` (:func:`hybrid.engine.initial_pose.initial_pose`; default identity, and the first GNSS
    fix with its track heading for the GNSS run, whose world is ENU).
    """
    if mode not in ("batch", "incremental"):
        raise ConfigError(f"mode {mode!r}: expected 'batch' or 'incremental'")
    gnss_options = gnss_options or GnssOptions()
    graph = sequence_graph_config(cfg.graph, seq, not gnss_options.derive)
    samples, gravity = imu_samples(seq)
    T_b_r = seq.calib.T_applanix_radar
    fixes: list[GnssFix] = []
    if use_gnss:
        if seq.gnss() is None and not seq.has_poses("radar"):
            log.warning("%s: no applanix/gnss.csv and no ground truth to derive fixes from: no "
                        "GNSS run", seq.name)
        else:
            fixes = gnss_fixes(seq, gnss_options)
    replay = replay_sequence(seq, model, cfg, initial_pose(initial), graph_cfg=graph,
                             device=device, progress=progress, front_end=front_end)
    runs: dict[str, RunEstimate] = {}
    plans = [("smoothed", replay.T_w_b0, [], graph)]
    if fixes:
        start = initial or "gnss"
        plans.append(("smoothed_gnss", initial_pose(start, fixes, graph.gnss_lever_arm_m), fixes,
                      gnss_start_graph(graph, fixes) if start == "gnss" else graph))
    for name, T_w_b0, fx, g in plans:
        if mode == "batch":
            res, secs = smooth_measurements(replay.sequence, replay.state_t_us, replay.measurements,
                                            samples, fx, T_w_b0, g, gravity)
        elif name == "smoothed":
            res, secs = replay.smoothed(), replay.graph_seconds
        else:
            gr = replay_sequence(seq, model, cfg, T_w_b0, gnss_fixes=fx, graph_cfg=g,
                                 device=device, progress=progress, network_outputs=replay.rel,
                                 front_end=front_end)
            res, secs = gr.smoothed(), gr.graph_seconds
        traj = Trajectory(t_us=res.t_us, T_world_sensor=res.T_w_b @ T_b_r)
        runs[name] = RunEstimate(res, traj, T_w_b0, fx, secs)
    open_loop = compose_open_loop(replay.rel.frames, replay.rel.pose, T_w_0=replay.T_w_b0 @ T_b_r)
    return SequenceEstimate(replay, open_loop, runs)
