"""Streaming ego-motion estimator: push sensor messages in time order, get poses as they come.

For mapping pipelines that receive radar, camera, IMU (and GNSS) messages live. The same
front end and factor graph as ``hybrid run-sequence --mode incremental``, one radar frame at
a time; the example (a generator of messages through the engine) is README's "Streaming API".

A radar frame ``(k-1, k)`` is processed as soon as its inputs are complete
(:mod:`hybrid.engine.assembly`: the IMU stream is the clock; the camera image of each stamp is
the reader's choice, :func:`hybrid.data.frames.camera_for_stamp`).

This class is the estimation engine of the project: ``hybrid run-sequence`` and ``hybrid
evaluate`` replay a recorded sequence through it (:mod:`hybrid.engine.replay`). It wires three
parts: the frame assembly (:class:`~hybrid.engine.assembly.FrameAssembler`: message buffers,
camera choice, the radar gap rule), the network step (:class:`~hybrid.engine.network_step.
NetworkStep`: one ``RaciNet.step`` with its temporal state carried) and the graph step
(:class:`~hybrid.engine.graph_step.GraphStep`: ``hybrid.bridge.network_to_measurement`` and
``IncrementalSmoother.add_state``).

Degraded input (a warning on the ``hybrid`` logger, never a crash):

* camera missing/late/in a blackout: the stamps without an image within
  ``max_camera_offset_s`` are flagged camera-missing (one warning per outage);
* radar scans more than ``max_gap_radar_s`` apart: the interval is propagated with the IMU only
  (``add_state(t, None, imu)``) and the network's temporal state is reset;
* an IMU gap inside a frame: the graph replaces the IMU factor by its gap bridge; a front end
  whose rotation is the gyro's (the shipped network) gets the radar's own yaw instead
  (:mod:`hybrid.engine.radar_yaw`: measured from the two scans alone, fed to it as a gap-filled
  gyro, and its rotation then enters the graph as measured); one whose rotation is its own (a
  scan matcher) runs as usual (it reads no gyro) and the network of a model that measures its
  rotation sees the linearly interpolated IMU (as ``resample_imu`` gives it);
* radar and IMU both missing over an interval: the graph restarts at the next frame from the
  latest estimate moved at constant velocity (``result()`` covers the new segment).

The batched network path (:func:`hybrid.engine.inference.predict_sequence`, windows of
frames, used by training validation) computes the same network step over the reader's frames;
``tests/test_engine.py`` holds the two equal.
"""
from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from graphs.config import GraphConfig, SolverKind
from graphs.types import GnssFix, SmootherResult
from hybrid.bridge import network_measures, network_to_measurement
from hybrid.constants import (GRAVITY_MPS2, MAX_ABS_POSITION_M, MAX_GNSS_SIGMA_M, MAX_IMU_ACC_MPS2,
                              MAX_IMU_GYRO_RPS, US_PER_S)
from hybrid.data.calib import Calibration
from hybrid.data.camera import resize_camera
from hybrid.data.config import DataConfig
from hybrid.data.radar import RadarScan
from hybrid.engine.assembly import FrameAssembler, Interval, has_imu_gap, imu_samples
from hybrid.engine.estimate import PoseEstimate
from hybrid.engine.front_end import FrontEnd, FrontEndOutput, RecordedFrontEnd
from hybrid.engine.graph_step import GraphStep, StateInput
from hybrid.engine.messages import check_camera, check_pose, check_scan_stamps, check_stamp, check_vector
from hybrid.engine.network_step import NetworkOutput, NetworkStep
from hybrid.engine.outages import OutageLog
from hybrid.engine.radar_yaw import GyroFreeYaw, run_with_radar_yaw
from hybrid.engine.smoothing import pose_frame_extrinsic
from hybrid.errors import ConfigError, DataError, GraphError, HybridError, SyncError

log = logging.getLogger(__name__)

__all__ = ["Estimator", "EstimatorOptions", "NetworkOutput", "PoseEstimate"]


@dataclass(frozen=True)
class EstimatorOptions:
    """Options of :class:`Estimator` (everything else comes from the checkpoint's config).

    Attributes:
        use_gnss: attach pushed GNSS fixes to the graph (else they are ignored).
        imu_gravity_included: the pushed ``acc_b`` is specific force including gravity (the
            preintegration then uses ``GRAVITY_MPS2``, else 0).
        gnss_lever_arm_m: antenna position in the body frame [m]; None: the graph config's.
        initial_vel_w: velocity at the first state [m/s] (world); None: from the first relative
            pose, as the batch path does (:func:`hybrid.engine.smoothing.smooth_measurements`).
        max_pending_s: radar scans may wait at most this long [s] for IMU/camera; more is a
            :class:`SyncError` (an IMU stream that stopped), which keeps memory bounded.
        timing_history: how many per-frame timings :attr:`Estimator.timings` keeps.
        cache_encodings: reuse the network's encoding of a frame's second radar scan and camera
            image as the next frame's first (``RaciNet`` stream cache): the same outputs, each
            scan and image encoded once instead of twice.
        camera_latency_s: how much later than the IMU a camera image may arrive [s]: the
            image of a radar stamp ``t`` is decided once an image at or after ``t`` arrived or
            the IMU passed ``t + max_camera_offset_s + camera_latency_s``.
    """

    use_gnss: bool = False
    imu_gravity_included: bool = True
    gnss_lever_arm_m: Optional[tuple[float, float, float]] = None
    initial_vel_w: Optional[tuple[float, float, float]] = None
    max_pending_s: float = 10.0
    timing_history: int = 10_000
    cache_encodings: bool = True
    camera_latency_s: float = 0.0


class Estimator:
    """Streaming front end (RaCI-Net by default) + ISAM2 estimator (see the module docstring).

    Args:
        checkpoint: a checkpoint path (``hybrid.checkpoint.load_model``), or None when
            ``config`` and ``model`` or ``front_end`` are given.
        calib: the vehicle's calibration (``T_applanix_radar`` maps network poses to the body).
        T_w_b0: (4, 4) body pose at the first radar stamp that starts a frame (default identity).
        model, config: an already loaded RaciNet and its :class:`hybrid.config.Config`.
        device: torch device of the network (``"cpu"``, ``"cuda"``...).
        options: :class:`EstimatorOptions`.
        overrides: ``--set`` style overrides applied on the checkpoint's config.
        network_outputs: outputs of an earlier pass over the same messages, by frame
            ``(t0_us, t1_us)`` (:class:`~hybrid.engine.front_end.RecordedFrontEnd`).
        front_end: what turns each radar frame into a relative pose
            (:class:`~hybrid.engine.front_end.FrontEnd`; ``hybrid.front_ends`` by name); default:
            the network's step (``model``). ``config`` then gives the data and graph settings.
    Raises:
        CheckpointError: unreadable checkpoint; ConfigError/GraphError: bad options.
    """

    def __init__(self, checkpoint: str | Path | None, calib: Calibration,
                 T_w_b0: Optional[np.ndarray] = None, *, model: Optional[torch.nn.Module] = None,
                 config: Any = None, device: torch.device | str = "cpu",
                 options: Optional[EstimatorOptions] = None, overrides: tuple[str, ...] = (),
                 network_outputs: Optional[dict[tuple[int, int], FrontEndOutput]] = None,
                 front_end: Optional[FrontEnd] = None) -> None:
        self.device = torch.device(device)
        if checkpoint is not None:
            from hybrid.checkpoint import load_model

            model, config, _ = load_model(checkpoint, self.device, overrides)
        elif config is None or (model is None and front_end is None):
            raise ConfigError("Estimator: give a checkpoint path, or config= with model= or "
                              "front_end=")
        self.model = model.to(self.device).eval() if model is not None else None
        self.config = config
        self.data_cfg: DataConfig = config.data
        self.options = options if options is not None else EstimatorOptions()
        self.calib = calib
        self.T_b_r = np.asarray(calib.T_applanix_radar, dtype=float)
        self._T_b_pose = pose_frame_extrinsic(calib, self.data_cfg)
        changes: dict[str, Any] = {"solver": SolverKind.INCREMENTAL}
        if self.options.gnss_lever_arm_m is not None:
            changes["gnss_lever_arm_m"] = tuple(float(a) for a in self.options.gnss_lever_arm_m)
        self.graph_cfg: GraphConfig = dataclasses.replace(config.graph, **changes)
        self.gravity_mps2 = GRAVITY_MPS2 if self.options.imu_gravity_included else 0.0
        self.T_w_b0 = check_pose(np.eye(4) if T_w_b0 is None else T_w_b0)
        if front_end is None:  # the default front end: the network's step
            front_end = NetworkStep(self.model, self.data_cfg, self._T_b_pose, self.device,
                                    self.options.cache_encodings, network_measures(config.model))
        if network_outputs is not None:
            front_end = RecordedFrontEnd(front_end, network_outputs)
        self.front_end: FrontEnd = front_end
        self._uses_camera = front_end.uses_camera
        self._radar_yaw = GyroFreeYaw(self.data_cfg.radar_cart_px, self.data_cfg.radar_cart_res_m,
                                      config.model.radar_correlation_max_shift_m)
        self._graph = GraphStep(self.graph_cfg, self.gravity_mps2, self.T_b_r,
                                self.options.initial_vel_w, self.options.timing_history)
        self.timings = self._graph.timings
        self._clear()

    # ---------------------------------------------------------------------------------- state

    def _clear(self) -> None:
        self._frames = FrameAssembler(self.data_cfg, self._uses_camera,
                                      self.options.imu_gravity_included,
                                      self.options.camera_latency_s, self.options.max_pending_s)
        self._graph.clear()
        self.front_end.reset()
        self._outages = OutageLog(self._uses_camera, self.data_cfg.max_camera_offset_s,
                                  self.graph_cfg.imu_max_gap_s)
        self._flushed = False

    def _check_open(self, sensor: str) -> None:
        """A stream ended by :meth:`flush` takes no more messages until :meth:`reset` (the
        frames it dropped cannot be assembled again, and the graph would see a gap it cannot
        bridge); refused at the call, the estimator stays as it was."""
        if self._flushed:
            raise SyncError(f"Estimator.push_{sensor.lower()}: the stream was ended by flush(); call "
                            "reset() (optionally with a new T_w_b0) to start another")

    def reset(self, T_w_b0: Optional[np.ndarray] = None) -> None:
        """Forget everything (buffers, graph, network state) and start again at ``T_w_b0``
        (default: the latest estimate, else the construction pose). Stamps may restart."""
        if T_w_b0 is not None:
            self.T_w_b0 = check_pose(T_w_b0)
        elif self._graph.latest is not None:
            self.T_w_b0 = self._graph.latest.T_w_b.copy()
        self._clear()
        log.info("estimator reset")

    @property
    def latest(self) -> Optional[PoseEstimate]:
        """The most recent estimate (None before the first frame)."""
        return self._graph.latest

    @property
    def num_states(self) -> int:
        return self._graph.n_states

    @property
    def gnss_rejected(self) -> int:
        """Fixes the smoother's innovation gate kept out (graphs/gnss_gate.py)."""
        return self._graph.gnss_rejected

    @property
    def pending_frames(self) -> int:
        """Radar intervals waiting for their inputs."""
        return len(self._frames.pending)

    @property
    def buffer_sizes(self) -> dict[str, int]:
        """Buffered messages: ``imu`` samples, ``camera`` images, ``gnss`` fixes, ``pending``
        radar intervals (bounded: older than any pending frame needs is dropped)."""
        return self._frames.sizes()

    def result(self) -> SmootherResult:
        """The smoothed trajectory so far (``graphs.types.SmootherResult``, body frame; the full
        ISAM2 estimate of every state, as ``run_sequence(mode="incremental")`` reports it).

        Raises:
            GraphError: no state yet.
        """
        if not self._graph.started:
            raise GraphError("Estimator.result: no state yet (push radar, IMU and camera first)")
        return self._graph.smoother.result()

    def segments(self) -> list[SmootherResult]:
        """Every graph segment so far, oldest first (``SmootherResult`` each): the segments
        closed by a restart (radar and IMU both missing), then the current one (full ISAM2)."""
        return self._graph.segments()

    # ------------------------------------------------------------------------------ messages

    def push_imu(self, t_us: int, omega_b: np.ndarray, acc_b: np.ndarray) -> list[PoseEstimate]:
        """One IMU sample in the body (Applanix) frame: ``omega_b`` (3,) [rad/s], ``acc_b`` (3,)
        [m/s^2] (gravity per ``options.imu_gravity_included``).

        Raises:
            SyncError: stamp not after the previous IMU stamp. DataError: wrong shape, NaN/inf.
        """
        self._check_open("IMU")
        t = check_stamp("IMU", t_us)
        w = check_vector("IMU", t, "omega_b", omega_b, "rad/s", max_abs=MAX_IMU_GYRO_RPS)
        a = check_vector("IMU", t, "acc_b", acc_b, "m/s^2", max_abs=MAX_IMU_ACC_MPS2)
        self._frames.check_order("IMU", t)
        self._frames.add_imu(t, w, a)
        return self._process()

    def push_radar(self, t_us: int, scan: RadarScan | np.ndarray) -> list[PoseEstimate]:
        """One radar scan: a polar :class:`RadarScan` or an already cartesian ``(P, P)`` float
        image in [0, 1], kept as the front end reads it (``FrontEnd.prepare_radar``: the
        network's cartesian image at the config's size; a scan matcher's polar scan).

        Raises:
            SyncError: stamp not after the previous scan's. DataError: wrong shape/dtype, NaN.
        """
        self._check_open("radar")
        t = check_stamp("radar", t_us)
        scan = check_scan_stamps(t, scan)
        prepared = self.front_end.prepare_radar(t, scan)  # what it reads
        self._frames.check_order("radar", t)
        # the radar's own yaw over an IMU gap reads the polar scan (else the checked image)
        self._frames.add_radar(t, prepared, scan if isinstance(scan, RadarScan) else prepared)
        return self._process()

    def push_camera(self, t_us: int, rgb: np.ndarray) -> list[PoseEstimate]:
        """One camera image, ``(H, W, 3)`` uint8 RGB at any size (resized like the reader).

        Raises:
            SyncError: stamp not after the previous image's. DataError: wrong shape or dtype.
        """
        self._check_open("camera")
        t = check_stamp("camera", t_us)
        img = check_camera(t, rgb)
        self._frames.check_order("camera", t)
        resized = (resize_camera(img, self.data_cfg.camera_height, self.data_cfg.camera_width)
                   if self._uses_camera else None)
        self._frames.add_camera(t, resized)
        return self._process()

    def push_gnss(self, t_us: int, pos_enu: np.ndarray, sigma_m: np.ndarray | float) -> list[PoseEstimate]:
        """One GNSS antenna fix: ``pos_enu`` (3,) [m], ``sigma_m`` (3,) or scalar [m] per axis.
        Ignored unless ``options.use_gnss``; a fix older than the latest state is dropped (logged).

        Raises:
            SyncError: stamp not after the previous fix's. DataError: wrong shape, NaN, sigma <= 0.
        """
        self._check_open("GNSS")
        t = check_stamp("GNSS", t_us)
        pos = check_vector("GNSS", t, "pos_enu", pos_enu, "m", max_abs=MAX_ABS_POSITION_M)
        sig = np.broadcast_to(np.asarray(sigma_m, dtype=float), (3,)) if np.ndim(sigma_m) == 0 else sigma_m
        sig = check_vector("GNSS", t, "sigma_m", sig, "m", max_abs=MAX_GNSS_SIGMA_M)
        if np.any(sig <= 0):
            raise DataError(f"GNSS at t={t} us: sigma_m must be > 0 m, got {sig}")
        self._frames.check_order("GNSS", t)
        self._frames.add_gnss(GnssFix(t, pos, sig.copy()) if self.options.use_gnss else None, t)
        return self._process()

    def poll(self) -> list[PoseEstimate]:
        """Process whatever has become ready (normally nothing: pushes process eagerly)."""
        return self._process()

    def flush(self) -> list[PoseEstimate]:
        """End of stream: process every frame whose IMU is complete, with the camera images that
        arrived (no more will come); frames still without IMU are dropped (logged)."""
        self._frames.flushing = True
        try:
            out = self._process()
        finally:
            self._frames.flushing = False
            self._flushed = True
        pending = self._frames.pending
        if pending:
            log.warning("flush: %d radar frame(s) from t=%d us without IMU up to their end dropped",
                        len(pending), pending[0].t0_us)
            pending.clear()
        self._frames.trim()
        return out

    # ---------------------------------------------------------------------------- processing

    def _process(self) -> list[PoseEstimate]:
        out: list[PoseEstimate] = []
        pending = self._frames.pending
        while pending and self._frames.ready(pending[0]):
            iv = pending.popleft()
            try:
                out.extend(self._handle_gap(iv) if iv.gap else self._handle_frame(iv))
            except HybridError:
                self._frames.trim()
                raise
        self._frames.trim()
        return out

    def _handle_gap(self, iv: Interval) -> list[PoseEstimate]:
        """A radar gap: the interval propagated with the IMU only (or, with an IMU gap too, a
        graph restart); the network's temporal state is reset."""
        imu = self._frames.imu_data()
        self.front_end.forget_state()
        if not self._graph.started:
            log.warning("radar gap [%d, %d] us (%.3f s > max_gap_radar_s %.3f s) before the "
                        "first frame: skipped", iv.t0_us, iv.t1_us,
                        (iv.t1_us - iv.t0_us) / US_PER_S, self.data_cfg.max_gap_radar_s)
            return []
        log.warning("radar gap [%d, %d] us (%.3f s > max_gap_radar_s %.3f s): propagated with "
                    "the IMU only; network state reset", iv.t0_us, iv.t1_us,
                    (iv.t1_us - iv.t0_us) / US_PER_S, self.data_cfg.max_gap_radar_s)
        samples = imu_samples(imu, iv.t0_us, iv.t1_us)
        imu_gap = has_imu_gap(samples, iv.t0_us, iv.t1_us, self.graph_cfg.imu_max_gap_s)
        self._outages.imu_gap(imu_gap, False, iv.t0_us, iv.t1_us)
        fixes = self._frames.gnss_for(iv.t0_us, iv.t1_us, first=False, started=True)
        if imu_gap:
            self.T_w_b0 = self._graph.restart(iv.t0_us, iv.t1_us)
            return []
        return [self._graph.add(StateInput(iv.t1_us, None, samples, fixes, used_imu=True))]

    def _handle_frame(self, iv: Interval) -> list[PoseEstimate]:
        """A network frame: the network step, then its state in the graph (started by the first
        frame)."""
        imu = self._frames.imu_data()
        if imu.t_us[0] > iv.t0_us:
            log.warning("radar frame [%d, %d] us starts before the first IMU sample (t=%d us): "
                        "dropped", iv.t0_us, iv.t1_us, int(imu.t_us[0]))
            self.front_end.forget_state()
            return []
        cameras = ((self._frames.choose_camera(iv.t0_us), self._frames.choose_camera(iv.t1_us))
                   if self._uses_camera else (None, None))
        samples = imu_samples(imu, iv.t0_us, iv.t1_us)
        imu_gap = has_imu_gap(samples, iv.t0_us, iv.t1_us, self.graph_cfg.imu_max_gap_s)
        radar_yaw = imu_gap and not self.front_end.measures["rotation_measured"]
        self._outages.imu_gap(imu_gap, radar_yaw, iv.t0_us, iv.t1_us)
        t_start = time.perf_counter()
        if radar_yaw and not isinstance(self.front_end, RecordedFrontEnd):
            output = run_with_radar_yaw(self.front_end, self._radar_yaw, iv, imu, cameras,
                                        self.T_b_r, self._T_b_pose)
        else:  # (a recorded output of an IMU-gap frame has the radar's yaw already)
            output = self.front_end.run(iv, imu, cameras)
        net_s = time.perf_counter() - t_start
        pose, cov, cam_ok, _ = output
        self._outages.camera(cam_ok, iv.t0_us, iv.t1_us)
        measures = dict(self.front_end.measures)
        measures["rotation_measured"] |= radar_yaw
        meas = network_to_measurement(pose, cov, self._T_b_pose, iv.t0_us, iv.t1_us, **measures)
        out = []
        first = not self._graph.started
        if first:
            out.append(self._graph.start(iv.t0_us, self.T_w_b0, meas))
        fixes = self._frames.gnss_for(iv.t0_us, iv.t1_us, first=first, started=True)
        out.append(self._graph.add(StateInput(iv.t1_us, meas, samples, fixes, used_imu=not imu_gap,
                                              network=output, network_s=net_s, radar_yaw=radar_yaw)))
        return out
