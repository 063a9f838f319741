"""Streaming ego-motion estimator: push sensor messages in time order, get poses as they come.

For mapping pipelines that receive radar, camera, IMU (and GNSS) messages live. The same
network and factor graph as ``hybrid run-sequence --mode incremental``, one radar frame at a
time::

    est = Estimator("raci.pt", calib, T_w_b0)
    for msg in stream:                       # each sensor in time order
        for pose in est.push_imu(t_us, omega_b, acc_b):   # or push_radar / push_camera / ...
            publish(pose.t_us, pose.T_w_radar, pose.cov_rot_trans)
    est.flush()

When a radar frame ``(k-1, k)`` is processed: as soon as its inputs are complete, i.e.

* IMU: a sample at or after ``t_k`` has arrived (the IMU stream is the clock);
* camera (when the model uses it): the image of each radar stamp is known: an image stamped
  ``>= t_k`` arrived, or the IMU passed ``t_k + max_camera_offset_s``. The image of a stamp is
  chosen by the reader's rule (:func:`hybrid.data.frames.camera_for_stamp`: the closest image,
  valid within ``max_camera_offset_s``), once per stamp, so the two frames sharing a stamp see
  the same image and flag.

This class is the estimation engine of the project: ``hybrid run-sequence`` and ``hybrid
evaluate`` replay a recorded sequence through it (:mod:`hybrid.engine.replay`). Per frame the
inputs are built exactly as the reader builds them (``polar_to_cartesian``, ``resize_camera``,
``resample_imu``, the raw samples around the interval for the preintegration), the network runs
one ``RaciNet.step`` with its temporal state carried, the output goes through
``hybrid.bridge.network_to_measurement`` and ``IncrementalSmoother.add_state``.

Degraded input (a warning on the ``hybrid`` logger, never a crash):

* camera missing/late/in a blackout: the stamps without an image within
  ``max_camera_offset_s`` are flagged camera-missing (one warning per outage);
* radar scans more than ``max_gap_radar_s`` apart: the interval is propagated with the IMU only
  (``add_state(t, None, imu)``) and the network's temporal state is reset;
* an IMU gap inside a frame: the network sees the linearly interpolated IMU (as
  ``resample_imu`` gives it), the graph replaces the IMU factor by its gap bridge;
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
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from graphs.config import GraphConfig, SolverKind
from graphs.smoother import IncrementalSmoother, InitialState
from graphs.types import GnssFix, ImuSamples, RelativePoseMeasurement, StateEstimate
from hybrid.bridge import adjoint, network_to_measurement, tangent_cov_to_network
from hybrid.constants import (GRAVITY_MPS2, MAX_ABS_POSITION_M, MAX_GNSS_SIGMA_M, MAX_IMU_ACC_MPS2,
                              MAX_IMU_GYRO_RPS, MAX_STAMP_US, MIN_STAMP_US, US_PER_S)
from hybrid.data.calib import Calibration
from hybrid.data.camera import resize_camera
from hybrid.data.config import DataConfig
from hybrid.data.frames import camera_for_stamp
from hybrid.data.imu import ImuData, ImuFrame, resample_imu
from hybrid.data.radar import RadarScan, polar_to_cartesian
from hybrid.errors import DataError, GraphError, HybridError, SyncError
from hybrid.geometry import inverse, pose_to_vec
from hybrid.engine.smoothing import initial_state, pose_frame_extrinsic

log = logging.getLogger(__name__)

# One network step's output: relative pose (6,) and covariance (6, 6) in network order, whether
# the camera pair was valid, the attention masks {name: (D,)}.
NetworkOutput = tuple[np.ndarray, np.ndarray, bool, dict[str, np.ndarray]]


@dataclass(frozen=True)
class EstimatorOptions:
    """Options of :class:`Estimator` (everything else comes from the checkpoint's config).

    Attributes:
        use_gnss: attach pushed GNSS fixes to the graph (else they are ignored).
        imu_gravity_included: the pushed ``acc_b`` is specific force including gravity (the
            preintegration then uses ``GRAVITY_MPS2``, else 0).
        gnss_lever_arm_m: antenna position in the body frame [m]; None: the graph config's.
        initial_vel_w: velocity at the first state [m/s] (world); None: from the first relative
            pose, as ``hybrid.engine.smoothing.smooth`` does.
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


@dataclass(frozen=True)
class PoseEstimate:
    """The estimate of one state (a radar stamp), as soon as it is available (filtered: the
    smoother's estimate when the state was added; :meth:`Estimator.result` gives the smoothed
    trajectory).

    Attributes:
        t_us: radar stamp [µs].
        T_w_b: (4, 4) body (Applanix) pose in the world frame ``w`` (that of ``T_w_b0``; ENU with GNSS).
        T_w_radar: (4, 4) ``T_w_b @ T_applanix_radar``.
        vel_w: (3,) velocity [m/s] in ``w``.
        bias: (6,) IMU bias ``[acc m/s^2, gyro rad/s]``.
        cov_rot_trans: (6, 6) marginal pose covariance, GTSAM order ``[rot rad, trans m]``, body
            frame (right perturbation ``T_w_b Exp(xi)``); NaN when not computed.
        cov_t_rpy_radar: (6, 6) the same uncertainty as the covariance of the network-order
            vector ``[x, y, z, roll, pitch, yaw]`` of ``T_w_radar`` (first order); NaN when not
            available.
        rel_pose_radar: (6,) network relative pose ``[t, rpy]`` of the frame ending here (frame of
            ``data.pose_frame``), None for the first and IMU-only states.
        rel_cov_t_rpy_radar: (6, 6) its network covariance, same order; None likewise.
        rel_masks: the network's attention masks of that frame ``{name: (D,)}``; None likewise.
        used_radar: the network ran on a radar pair for this interval (False: first state or
            IMU-only propagation over a radar gap).
        used_camera: the network saw a valid camera pair.
        used_imu: the graph has an IMU factor for this interval (False: first state, IMU gap).
        n_gnss: GNSS fixes attached in this interval.
        network_s, graph_s: time spent in the network step and in the graph update [s].
        initial: the first state (the prior at ``T_w_b0``).
    """

    t_us: int
    T_w_b: np.ndarray
    T_w_radar: np.ndarray
    vel_w: np.ndarray
    bias: np.ndarray
    cov_rot_trans: np.ndarray
    cov_t_rpy_radar: np.ndarray
    rel_pose_radar: Optional[np.ndarray] = None
    rel_cov_t_rpy_radar: Optional[np.ndarray] = None
    used_radar: bool = False
    used_camera: bool = False
    used_imu: bool = False
    n_gnss: int = 0
    network_s: float = 0.0
    graph_s: float = 0.0
    initial: bool = False
    rel_masks: Optional[dict[str, np.ndarray]] = None

    @property
    def imu_only(self) -> bool:
        """The interval ending here was propagated without a network relative pose."""
        return not (self.used_radar or self.initial)


@dataclass
class _Interval:
    """A radar interval waiting for its inputs: a network frame, or a gap (IMU only)."""

    t0_us: int
    t1_us: int
    radar0: Optional[np.ndarray]  # (P, P) float32 cartesian images
    radar1: Optional[np.ndarray]
    gap: bool


@dataclass
class _CameraChoice:
    """The camera image chosen for one radar stamp."""

    rgb: Optional[np.ndarray]  # (H, W, 3) uint8 at the network size, or None
    ok: bool  # closest image within max_camera_offset_s


def _stamp(sensor: str, t_us: Any) -> int:
    if isinstance(t_us, (bool, np.bool_)) or not isinstance(t_us, (int, np.integer)):
        raise DataError(f"{sensor}: expected an integer microsecond stamp t_us, got "
                        f"{t_us!r} ({type(t_us).__name__})")
    if not MIN_STAMP_US <= int(t_us) <= MAX_STAMP_US:  # checked before any state changes
        raise DataError(f"{sensor}: stamp t={int(t_us)} us outside {MIN_STAMP_US}..{MAX_STAMP_US} us "
                        "(0 .. the year 2100 since the epoch): message rejected")
    return int(t_us)


def _vector(sensor: str, t_us: int, name: str, value: Any, unit: str, n: int = 3,
            max_abs: float = np.inf) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise DataError(f"{sensor} at t={t_us} us: {name} must be numeric ({unit}), got "
                        f"{type(value).__name__}") from err
    if a.shape != (n,):
        raise DataError(f"{sensor} at t={t_us} us: {name} expected shape ({n},) [{unit}], got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise DataError(f"{sensor} at t={t_us} us: {name} holds "
                        f"{int(np.size(a) - np.count_nonzero(np.isfinite(a)))} NaN/inf value(s) "
                        f"(expected finite [{unit}])")
    if np.any(np.abs(a) > max_abs):
        raise DataError(f"{sensor} at t={t_us} us: {name} = {a.tolist()} {unit} is outside the "
                        f"plausible range +-{max_abs:.6g} {unit}: message rejected")
    return a


class Estimator:
    """Streaming RaCI-Net + ISAM2 estimator (see the module docstring).

    Args:
        checkpoint: a checkpoint path (``hybrid.checkpoint.load_model``), or None when
            ``model`` and ``config`` are given.
        calib: the vehicle's calibration (``T_applanix_radar`` maps network poses to the body).
        T_w_b0: (4, 4) body pose at the first radar stamp that starts a frame (default identity).
        model, config: an already loaded RaciNet and its :class:`hybrid.config.Config`.
        device: torch device of the network (``"cpu"``, ``"cuda"``...).
        options: :class:`EstimatorOptions`.
        overrides: ``--set`` style overrides applied on the checkpoint's config.
    Raises:
        CheckpointError: unreadable checkpoint; ConfigError/GraphError: bad options.
    """

    def __init__(self, checkpoint: str | Path | None, calib: Calibration,
                 T_w_b0: Optional[np.ndarray] = None, *, model: Optional[torch.nn.Module] = None,
                 config: Any = None, device: torch.device | str = "cpu",
                 options: Optional[EstimatorOptions] = None, overrides: tuple[str, ...] = (),
                 network_outputs: Optional[dict[tuple[int, int], NetworkOutput]] = None) -> None:
        from hybrid.errors import ConfigError

        self.device = torch.device(device)
        if checkpoint is not None:
            from hybrid.checkpoint import load_model

            model, config, _ = load_model(checkpoint, self.device, overrides)
        elif model is None or config is None:
            raise ConfigError("Estimator: give a checkpoint path, or both model= and config=")
        self.model = model.to(self.device).eval()
        self.config = config
        self.data_cfg: DataConfig = config.data
        self.options = options if options is not None else EstimatorOptions()
        # Outputs of an earlier pass over the same messages, by frame ``(t0_us, t1_us)``: the
        # network's step depends on the messages alone (never on the graph), so a second graph
        # over the same drive (an offline GNSS run) reuses them instead of running it again.
        self._network_outputs = network_outputs
        self.calib = calib
        self.T_b_r = np.asarray(calib.T_applanix_radar, dtype=float)
        self._T_b_pose = pose_frame_extrinsic(calib, self.data_cfg)
        changes: dict[str, Any] = {"solver": SolverKind.INCREMENTAL}
        if self.options.gnss_lever_arm_m is not None:
            changes["gnss_lever_arm_m"] = tuple(float(a) for a in self.options.gnss_lever_arm_m)
        self.graph_cfg: GraphConfig = dataclasses.replace(config.graph, **changes)
        self.gravity_mps2 = GRAVITY_MPS2 if self.options.imu_gravity_included else 0.0
        self._uses_camera = bool(getattr(self.model.cfg, "use_camera", True))
        self.T_w_b0 = self._check_pose(np.eye(4) if T_w_b0 is None else T_w_b0)
        self.timings: dict[str, deque] = {"network_s": deque(maxlen=self.options.timing_history),
                                          "graph_s": deque(maxlen=self.options.timing_history)}
        self._clear()

    # ---------------------------------------------------------------------------------- state

    @staticmethod
    def _check_pose(T: np.ndarray) -> np.ndarray:
        T = np.asarray(T, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise DataError(f"Estimator: T_w_b0 must be a finite (4, 4) pose, got shape {T.shape}")
        return T

    def _clear(self) -> None:
        # IMU buffer (body frame): stamps [us], omega [rad/s], acc [m/s^2]
        self._imu_t: deque[int] = deque()
        self._imu_w: deque[np.ndarray] = deque()
        self._imu_a: deque[np.ndarray] = deque()
        # camera buffer: stamps and images at the network size
        self._cam_t: deque[int] = deque()
        self._cam_img: deque[np.ndarray] = deque()
        self._cam_choice: dict[int, _CameraChoice] = {}
        self._gnss: deque[GnssFix] = deque()
        self._last_t = {"IMU": None, "radar": None, "camera": None, "GNSS": None}
        self._prev_radar: Optional[tuple[int, np.ndarray]] = None
        self._pending: deque[_Interval] = deque()
        self._smoother: Optional[IncrementalSmoother] = None
        self._segments: list = []  # SmootherResult of each segment closed by a graph restart
        self._net_state = None
        self._net_cache, self._net_cache_t_us = None, None  # encodings of the scan/image at a stamp
        self._latest: Optional[PoseEstimate] = None
        self._flushing = False
        self._camera_out = False
        self._imu_gap_out = False
        self._n_states = 0
        self.gnss_rejected = 0  # fixes the smoother's innovation gate kept out (graphs/gnss_gate.py)

    def reset(self, T_w_b0: Optional[np.ndarray] = None) -> None:
        """Forget everything (buffers, graph, network state) and start again at ``T_w_b0``
        (default: the latest estimate, else the construction pose). Stamps may restart."""
        if T_w_b0 is not None:
            self.T_w_b0 = self._check_pose(T_w_b0)
        elif self._latest is not None:
            self.T_w_b0 = self._latest.T_w_b.copy()
        self._clear()
        log.info("estimator reset")

    @property
    def latest(self) -> Optional[PoseEstimate]:
        """The most recent estimate (None before the first frame)."""
        return self._latest

    @property
    def num_states(self) -> int:
        return self._n_states

    @property
    def pending_frames(self) -> int:
        """Radar intervals waiting for their inputs."""
        return len(self._pending)

    @property
    def buffer_sizes(self) -> dict[str, int]:
        """Buffered messages: ``imu`` samples, ``camera`` images, ``gnss`` fixes, ``pending``
        radar intervals (bounded: older than any pending frame needs is dropped)."""
        return {"imu": len(self._imu_t), "camera": len(self._cam_t), "gnss": len(self._gnss),
                "pending": len(self._pending)}

    def result(self):
        """The smoothed trajectory so far (``graphs.types.SmootherResult``, body frame; the full
        ISAM2 estimate of every state, as ``run_sequence(mode="incremental")`` reports it).

        Raises:
            GraphError: no state yet.
        """
        if self._smoother is None:
            raise GraphError("Estimator.result: no state yet (push radar, IMU and camera first)")
        return self._smoother.result()

    def segments(self) -> list:
        """Every graph segment so far, oldest first (``SmootherResult`` each): the segments
        closed by a restart (radar and IMU both missing), then the current one (full ISAM2)."""
        return self._segments + ([self._smoother.result()] if self._smoother is not None else [])

    # ------------------------------------------------------------------------------ messages

    def _check_order(self, sensor: str, t_us: int) -> None:
        last = self._last_t[sensor]
        if last is not None and t_us <= last:
            what = "duplicate" if t_us == last else "out-of-order"
            raise SyncError(f"{sensor}: {what} stamp t={t_us} us after t={last} us (push each "
                            "sensor's messages in strictly increasing time order)")

    def push_imu(self, t_us: int, omega_b: np.ndarray, acc_b: np.ndarray) -> list[PoseEstimate]:
        """One IMU sample in the body (Applanix) frame: ``omega_b`` (3,) [rad/s], ``acc_b`` (3,)
        [m/s^2] (gravity per ``options.imu_gravity_included``).

        Raises:
            SyncError: stamp not after the previous IMU stamp. DataError: wrong shape, NaN/inf.
        """
        t = _stamp("IMU", t_us)
        w = _vector("IMU", t, "omega_b", omega_b, "rad/s", max_abs=MAX_IMU_GYRO_RPS)
        a = _vector("IMU", t, "acc_b", acc_b, "m/s^2", max_abs=MAX_IMU_ACC_MPS2)
        self._check_order("IMU", t)
        self._last_t["IMU"] = t
        self._imu_t.append(t)
        self._imu_w.append(w)
        self._imu_a.append(a)
        return self._process()

    def push_radar(self, t_us: int, scan: RadarScan | np.ndarray) -> list[PoseEstimate]:
        """One radar scan: a polar :class:`RadarScan` (converted with ``polar_to_cartesian`` at the
        config's size) or an already cartesian ``(P, P)`` float image in [0, 1].

        Raises:
            SyncError: stamp not after the previous scan's. DataError: wrong shape/dtype, NaN.
        """
        t = _stamp("radar", t_us)
        px, res = self.data_cfg.radar_cart_px, self.data_cfg.radar_cart_res_m
        if isinstance(scan, RadarScan):
            self._check_order("radar", t)
            img = polar_to_cartesian(scan, px, res)
        else:
            img = np.asarray(scan)
            if img.shape != (px, px) or img.dtype.kind != "f":
                raise DataError(f"radar scan at t={t} us: expected a RadarScan or a ({px}, {px}) "
                                f"float cartesian image, got shape {img.shape} dtype {img.dtype}")
            if not np.all(np.isfinite(img)):
                raise DataError(f"radar scan at t={t} us: cartesian image holds NaN/inf values "
                                "(expected finite power in [0, 1])")
            self._check_order("radar", t)
            img = img.astype(np.float32, copy=False)
        pending_s = (t - self._pending[0].t0_us) / US_PER_S if self._pending else 0.0
        if pending_s > self.options.max_pending_s:
            raise SyncError(f"radar scan at t={t} us: {len(self._pending)} radar frame(s) "
                            f"({pending_s:.2f} s) still wait for IMU up to t={self._pending[0].t1_us} us "
                            f"(latest IMU t={self._last_t['IMU']} us, max_pending_s "
                            f"{self.options.max_pending_s} s); push IMU in time order")
        self._last_t["radar"] = t
        if self._prev_radar is not None:
            t_prev, img_prev = self._prev_radar
            gap = (t - t_prev) > self.data_cfg.max_gap_radar_s * US_PER_S
            self._pending.append(_Interval(t_prev, t, img_prev, img, gap))
        self._prev_radar = (t, img)
        return self._process()

    def push_camera(self, t_us: int, rgb: np.ndarray) -> list[PoseEstimate]:
        """One camera image, ``(H, W, 3)`` uint8 RGB at any size (resized like the reader).

        Raises:
            SyncError: stamp not after the previous image's. DataError: wrong shape or dtype.
        """
        t = _stamp("camera", t_us)
        img = np.asarray(rgb)
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8 or 0 in img.shape:
            raise DataError(f"camera image at t={t} us: expected (H, W, 3) uint8 RGB, got shape "
                            f"{img.shape} dtype {img.dtype}")
        self._check_order("camera", t)
        self._last_t["camera"] = t
        if self._uses_camera:
            self._cam_t.append(t)
            self._cam_img.append(resize_camera(img, self.data_cfg.camera_height,
                                               self.data_cfg.camera_width))
        return self._process()

    def push_gnss(self, t_us: int, pos_enu: np.ndarray, sigma_m: np.ndarray | float) -> list[PoseEstimate]:
        """One GNSS antenna fix: ``pos_enu`` (3,) [m], ``sigma_m`` (3,) or scalar [m] per axis.
        Ignored unless ``options.use_gnss``; a fix older than the latest state is dropped (logged).

        Raises:
            SyncError: stamp not after the previous fix's. DataError: wrong shape, NaN, sigma <= 0.
        """
        t = _stamp("GNSS", t_us)
        pos = _vector("GNSS", t, "pos_enu", pos_enu, "m", max_abs=MAX_ABS_POSITION_M)
        sig = np.broadcast_to(np.asarray(sigma_m, dtype=float), (3,)) if np.ndim(sigma_m) == 0 else sigma_m
        sig = _vector("GNSS", t, "sigma_m", sig, "m", max_abs=MAX_GNSS_SIGMA_M)
        if np.any(sig <= 0):
            raise DataError(f"GNSS at t={t} us: sigma_m must be > 0 m, got {sig}")
        self._check_order("GNSS", t)
        self._last_t["GNSS"] = t
        if self.options.use_gnss:
            self._gnss.append(GnssFix(t, pos, sig.copy()))
        return self._process()

    def poll(self) -> list[PoseEstimate]:
        """Process whatever has become ready (normally nothing: pushes process eagerly)."""
        return self._process()

    def flush(self) -> list[PoseEstimate]:
        """End of stream: process every frame whose IMU is complete, with the camera images that
        arrived (no more will come); frames still without IMU are dropped (logged)."""
        self._flushing = True
        try:
            out = self._process()
        finally:
            self._flushing = False
        if self._pending:
            log.warning("flush: %d radar frame(s) from t=%d us without IMU up to their end dropped",
                        len(self._pending), self._pending[0].t0_us)
            self._pending.clear()
        self._trim()
        return out

    # ---------------------------------------------------------------------------- readiness

    def _imu_clock(self) -> Optional[int]:
        return self._imu_t[-1] if self._imu_t else None

    def _choose_camera(self, t_us: int) -> Optional[_CameraChoice]:
        """The camera image of radar stamp ``t_us`` once it is known, else None (wait): known
        when an image stamped at or after ``t_us`` arrived (later ones are farther), or the IMU
        clock passed ``t_us + max_camera_offset_s + camera_latency_s`` (later ones would be out
        of the offset).
        The choice itself is the reader's rule, :func:`hybrid.data.frames.camera_for_stamp`."""
        if t_us in self._cam_choice:
            return self._cam_choice[t_us]
        offset_us = (self.data_cfg.max_camera_offset_s + self.options.camera_latency_s) * US_PER_S
        stamps = self._cam_t
        last = stamps[-1] if stamps else None
        if not self._flushing and not (last is not None and last >= t_us):
            clock = self._imu_clock()
            if clock is None or clock <= t_us + offset_us:
                return None
        choice = _CameraChoice(None, False)
        if stamps:
            arr = np.fromiter(stamps, dtype=np.int64, count=len(stamps))
            k = camera_for_stamp(arr, t_us, self.data_cfg.max_camera_offset_s)
            if k is not None:
                choice = _CameraChoice(self._cam_img[k], True)
        self._cam_choice[t_us] = choice
        return choice

    def _ready(self, iv: _Interval) -> bool:
        clock = self._imu_clock()
        if clock is None or clock < iv.t1_us:
            return False
        if iv.gap or not self._uses_camera:
            return True
        return self._choose_camera(iv.t0_us) is not None and self._choose_camera(iv.t1_us) is not None

    # ---------------------------------------------------------------------------- processing

    def _process(self) -> list[PoseEstimate]:
        out: list[PoseEstimate] = []
        while self._pending and self._ready(self._pending[0]):
            iv = self._pending.popleft()
            try:
                out.extend(self._handle(iv))
            except HybridError:
                self._trim()
                raise
        self._trim()
        return out

    def _imu_data(self) -> ImuData:
        return ImuData(np.fromiter(self._imu_t, dtype=np.int64, count=len(self._imu_t)),
                       np.array(self._imu_w), np.array(self._imu_a), ImuFrame.APPLANIX,
                       self.options.imu_gravity_included)

    def _imu_samples(self, imu: ImuData, t0_us: int, t1_us: int) -> ImuSamples:
        """The samples the preintegration of [t0, t1] needs (last at/before t0 .. first at/after t1)."""
        lo = max(int(np.searchsorted(imu.t_us, t0_us, side="right")) - 1, 0)
        hi = min(int(np.searchsorted(imu.t_us, t1_us, side="left")) + 1, len(imu))
        return ImuSamples(imu.t_us[lo:hi], imu.acc[lo:hi], imu.omega[lo:hi])

    def _imu_gap(self, samples: ImuSamples, t0_us: int, t1_us: int) -> bool:
        inside = samples.t_us[(samples.t_us > t0_us) & (samples.t_us < t1_us)]
        edges = np.concatenate([[t0_us], inside, [t1_us]])
        first_ok = samples.t_us[0] <= t0_us
        return (not first_ok) or bool(np.any(np.diff(edges) > self.graph_cfg.imu_max_gap_s * US_PER_S))

    def _gnss_for(self, t0_us: int, t1_us: int, first: bool) -> list[GnssFix]:
        fixes = []
        while self._gnss and self._gnss[0].t_us <= t1_us:
            fix = self._gnss.popleft()
            if fix.t_us > t0_us or (first and fix.t_us == t0_us):
                fixes.append(fix)
            elif self._smoother is not None:
                log.warning("GNSS fix at t=%d us arrived after the state at t=%d us was added: "
                            "dropped", fix.t_us, t0_us)
        return fixes

    def _network(self, iv: _Interval, imu: ImuData) -> NetworkOutput:
        """One ``RaciNet.step``: relative pose (6,), covariance (6, 6) (network order), whether
        the camera pair was valid, and the attention masks ``{name: (D,)}``."""
        if self._network_outputs is not None:
            try:
                return self._network_outputs[(iv.t0_us, iv.t1_us)]
            except KeyError:  # the recorded pass assembled other frames: a bug, not user input
                raise RuntimeError(f"Estimator: no recorded network output for the frame "
                                   f"[{iv.t0_us}, {iv.t1_us}] us") from None
        cfg = self.data_cfg
        h, w = cfg.camera_height, cfg.camera_width
        cam_valid = [False, False]
        images = []
        if self._uses_camera:
            for n, t in enumerate((iv.t0_us, iv.t1_us)):
                c = self._choose_camera(t)
                cam_valid[n] = bool(c.ok)
                images.append(c.rgb if cam_valid[n] else np.zeros((h, w, 3), np.uint8))
        dev = self.device
        imu_res = resample_imu(imu, iv.t0_us, iv.t1_us, cfg.imu_samples).astype(np.float32)
        radar = torch.from_numpy(np.stack([iv.radar0, iv.radar1])[None, :, None]).to(dev)
        camera = None
        if self._uses_camera:
            chw = np.stack(images).transpose(0, 3, 1, 2).astype(np.float32) / np.float32(255.0)
            camera = torch.from_numpy(np.ascontiguousarray(chw))[None].to(dev)
        with torch.no_grad():
            out = self.model.step(radar, camera, torch.from_numpy(imu_res)[None].to(dev),
                                  camera_valid=torch.tensor([cam_valid], dtype=torch.bool, device=dev),
                                  radar_valid=torch.ones(1, 2, dtype=torch.bool, device=dev),
                                  state=self._net_state,
                                  cache=self._net_cache if self._net_cache_t_us == iv.t0_us else None,
                                  frame_dt_s=torch.tensor([(iv.t1_us - iv.t0_us) * 1e-6], device=dev),
                                  R_pose_body=torch.from_numpy(
                                      np.ascontiguousarray(self._T_b_pose[:3, :3].T, dtype=np.float32)).to(dev))
        self._net_state = out.state
        if self.options.cache_encodings:  # valid for the next frame that starts at this stamp
            self._net_cache, self._net_cache_t_us = out.cache, iv.t1_us
        pose = out.pose[0, 0].double().cpu().numpy()
        cov = out.cov[0, 0].double().cpu().numpy()
        masks = {name: m[0, 0].float().cpu().numpy() for name, m in out.masks.items()}
        return pose, cov, bool(cam_valid[0] and cam_valid[1]), masks

    def _warn_camera(self, ok: bool, t0_us: int, t1_us: int) -> None:
        if not self._uses_camera:
            return
        if not ok and not self._camera_out:
            log.warning("camera missing for the radar frame [%d, %d] us (no image within %.3f s "
                        "of a radar stamp): the network runs with the camera flagged missing "
                        "until it is back", t0_us, t1_us, self.data_cfg.max_camera_offset_s)
        elif ok and self._camera_out:
            log.info("camera back at the radar frame [%d, %d] us", t0_us, t1_us)
        self._camera_out = not ok

    def _warn_imu_gap(self, gap: bool, t0_us: int, t1_us: int) -> None:
        if gap and not self._imu_gap_out:
            log.warning("IMU gap (> %.3f s) inside the radar interval [%d, %d] us: the IMU factor "
                        "is replaced by the graph's gap bridge", self.graph_cfg.imu_max_gap_s,
                        t0_us, t1_us)
        self._imu_gap_out = gap

    def _handle(self, iv: _Interval) -> list[PoseEstimate]:
        imu = self._imu_data()
        if iv.gap:
            self._net_state = None
            if self._smoother is None:
                log.warning("radar gap [%d, %d] us (%.3f s > max_gap_radar_s %.3f s) before the "
                            "first frame: skipped", iv.t0_us, iv.t1_us,
                            (iv.t1_us - iv.t0_us) / US_PER_S, self.data_cfg.max_gap_radar_s)
                return []
            log.warning("radar gap [%d, %d] us (%.3f s > max_gap_radar_s %.3f s): propagated with "
                        "the IMU only; network state reset", iv.t0_us, iv.t1_us,
                        (iv.t1_us - iv.t0_us) / US_PER_S, self.data_cfg.max_gap_radar_s)
            samples = self._imu_samples(imu, iv.t0_us, iv.t1_us)
            imu_gap = self._imu_gap(samples, iv.t0_us, iv.t1_us)
            self._warn_imu_gap(imu_gap, iv.t0_us, iv.t1_us)
            fixes = self._gnss_for(iv.t0_us, iv.t1_us, first=False)
            if imu_gap:
                return self._restart(iv)
            return [self._add(iv.t1_us, None, samples, fixes, None, None, False, False, True, 0.0)]
        if imu.t_us[0] > iv.t0_us:
            log.warning("radar frame [%d, %d] us starts before the first IMU sample (t=%d us): "
                        "dropped", iv.t0_us, iv.t1_us, int(imu.t_us[0]))
            self._net_state = None
            return []
        t_start = time.perf_counter()
        pose, cov, cam_ok, masks = self._network(iv, imu)
        net_s = time.perf_counter() - t_start
        self._warn_camera(cam_ok, iv.t0_us, iv.t1_us)
        meas = network_to_measurement(pose, cov, self._T_b_pose, iv.t0_us, iv.t1_us)
        samples = self._imu_samples(imu, iv.t0_us, iv.t1_us)
        imu_gap = self._imu_gap(samples, iv.t0_us, iv.t1_us)
        self._warn_imu_gap(imu_gap, iv.t0_us, iv.t1_us)
        out = []
        first = self._smoother is None
        if first:
            out.append(self._start(iv.t0_us, meas))
        fixes = self._gnss_for(iv.t0_us, iv.t1_us, first=first)
        out.append(self._add(iv.t1_us, meas, samples, fixes, pose, cov, True, cam_ok, not imu_gap,
                             net_s, masks))
        return out

    def _restart(self, iv: _Interval) -> list[PoseEstimate]:
        """Radar and IMU both missing over ``iv``: nothing constrains the motion there, so the
        graph restarts at the next frame from the latest estimate moved at constant velocity
        (``result()`` then covers the new segment only)."""
        last = self._latest
        T = last.T_w_b.copy()
        if np.all(np.isfinite(last.vel_w)):
            T[:3, 3] += last.vel_w * (iv.t1_us - last.t_us) / US_PER_S
        log.warning("radar gap and IMU gap over [%d, %d] us: no measurement of the motion; the "
                    "graph restarts at the next frame from the latest estimate (constant velocity)",
                    iv.t0_us, iv.t1_us)
        self.T_w_b0 = T
        self._segments.append(self._smoother.result())
        self._smoother = None
        return []

    def _start(self, t_us: int, first: RelativePoseMeasurement) -> PoseEstimate:
        if self.options.initial_vel_w is not None:
            init = InitialState.make(t_us, self.T_w_b0, np.asarray(self.options.initial_vel_w, float))
        else:
            init = initial_state(t_us, self.T_w_b0, first, self.graph_cfg)
        try:
            self._smoother = IncrementalSmoother(self.graph_cfg, self.gravity_mps2, init, use_imu=True)
        except ValueError as err:
            raise GraphError(f"Estimator: initial state at t={t_us} us: {err}") from err
        res = self._smoother.result()
        est = StateEstimate(int(res.t_us[0]), res.T_w_b[0], res.vel_w[0], res.bias[0],
                            res.cov_rot_trans[0])
        return self._record(est, None, None, False, False, False, 0, 0.0, 0.0, initial=True)

    def _add(self, t_us: int, meas: Optional[RelativePoseMeasurement], samples: ImuSamples,
             fixes: list[GnssFix], pose: Optional[np.ndarray], cov: Optional[np.ndarray],
             used_radar: bool, used_camera: bool, used_imu: bool, net_s: float,
             masks: Optional[dict[str, np.ndarray]] = None) -> PoseEstimate:
        t_start = time.perf_counter()
        n_rejected = self._smoother.gnss_gate.n_rejected
        try:
            est = self._smoother.add_state(t_us, meas, samples, fixes)
        except ValueError as err:
            raise GraphError(f"Estimator: state at t={t_us} us: {err}") from err
        rejected = self._smoother.gnss_gate.n_rejected - n_rejected
        if rejected and not self.gnss_rejected:
            log.warning("GNSS fix at t=%d us rejected by the innovation gate; later rejections are "
                        "counted in Estimator.gnss_rejected", fixes[0].t_us)
        self.gnss_rejected += rejected
        graph_s = time.perf_counter() - t_start
        if used_radar:
            self.timings["network_s"].append(net_s)
        self.timings["graph_s"].append(graph_s)
        return self._record(est, pose, cov, used_radar, used_camera, used_imu, len(fixes) - rejected,
                            net_s, graph_s, masks=masks)

    def _record(self, est: StateEstimate, pose, cov, used_radar: bool, used_camera: bool,
                used_imu: bool, n_gnss: int, net_s: float, graph_s: float,
                initial: bool = False, masks: Optional[dict[str, np.ndarray]] = None) -> PoseEstimate:
        T_w_r = est.T_w_b @ self.T_b_r
        cov_r = np.full((6, 6), np.nan)
        if np.all(np.isfinite(est.cov_rot_trans)):
            Ad = adjoint(inverse(self.T_b_r))  # body-frame tangent -> radar-frame tangent
            try:
                cov_r = tangent_cov_to_network(pose_to_vec(T_w_r), Ad @ est.cov_rot_trans @ Ad.T)
            except GraphError as err:  # gimbal lock of the radar's Euler angles: not for cars
                log.debug("no [t, rpy] covariance at t=%d us: %s", est.t_us, err)
        rec = PoseEstimate(
            t_us=int(est.t_us), T_w_b=est.T_w_b, T_w_radar=T_w_r, vel_w=est.vel_w, bias=est.bias,
            cov_rot_trans=est.cov_rot_trans, cov_t_rpy_radar=cov_r,
            rel_pose_radar=pose, rel_cov_t_rpy_radar=cov, used_radar=used_radar,
            used_camera=used_camera, used_imu=used_imu, n_gnss=n_gnss, network_s=net_s,
            graph_s=graph_s, initial=initial, rel_masks=masks)
        self._latest = rec
        self._n_states += 1
        return rec

    # ------------------------------------------------------------------------------- memory

    def _trim(self) -> None:
        """Drop IMU samples, camera images and choices older than any pending frame needs."""
        if self._pending:
            t_need = self._pending[0].t0_us
        elif self._prev_radar is not None:
            t_need = self._prev_radar[0]
        else:
            return
        # IMU: keep the last sample at or before t_need.
        while len(self._imu_t) >= 2 and self._imu_t[1] <= t_need:
            self._imu_t.popleft()
            self._imu_w.popleft()
            self._imu_a.popleft()
        # Camera: keep the last image at or before t_need (the closest image may lie before it).
        while len(self._cam_t) >= 2 and self._cam_t[1] <= t_need:
            self._cam_t.popleft()
            self._cam_img.popleft()
        for t in [t for t in self._cam_choice if t < t_need]:
            del self._cam_choice[t]
        # GNSS: fixes before the oldest interval can no longer be attached.
        while self._gnss and self._gnss[0].t_us < t_need:
            log.debug("GNSS fix at t=%d us before the state at t=%d us: dropped",
                      self._gnss.popleft().t_us, t_need)
