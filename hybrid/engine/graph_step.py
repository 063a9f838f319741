"""The engine's graph step: each radar interval's measurements into ISAM2, one state per stamp.

The first frame starts the graph (:func:`hybrid.engine.smoothing.initial_state`: the first pose
with the velocity of the first relative pose); every interval then adds one state with its
network relative pose (or none over a radar gap), its IMU samples (preintegrated, or bridged
over an IMU gap) and its GNSS fixes (gated by the smoother's innovation test). Radar and IMU
both missing over an interval: nothing measures the motion there, so the graph restarts at the
next frame (:meth:`GraphStep.restart`). Each state becomes a :class:`PoseEstimate`.
"""
from __future__ import annotations

import logging
import time
from collections import deque
from dataclasses import dataclass
from typing import Optional

import numpy as np

from graphs.config import GraphConfig
from graphs.incremental import IncrementalSmoother
from graphs.initial_state import InitialState
from graphs.types import GnssFix, ImuSamples, RelativePoseMeasurement, SmootherResult, StateEstimate
from hybrid.bridge import adjoint, tangent_cov_to_network
from hybrid.constants import US_PER_S
from hybrid.engine.estimate import PoseEstimate
from hybrid.engine.front_end import FrontEndOutput as NetworkOutput
from hybrid.engine.smoothing import initial_state
from hybrid.errors import GraphError
from hybrid.geometry import inverse, pose_to_vec

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StateInput:
    """What one radar interval brings to the graph.

    Attributes:
        t_us: the new state's stamp (the interval's end) [µs].
        measurement: the network relative pose as a body-frame measurement; None over a gap.
        imu: the raw samples around the interval (body frame).
        gnss: the fixes of the interval.
        used_imu: the samples are preintegrated (False: an IMU gap, bridged by the graph).
        network: the network step's output (None over a gap) and the seconds it took.
        radar_yaw: the measurement's rotation is the radar's own yaw (an IMU gap inside a
            frame of a front end whose rotation is otherwise the gyro's).
    """

    t_us: int
    measurement: Optional[RelativePoseMeasurement]
    imu: ImuSamples
    gnss: list[GnssFix]
    used_imu: bool
    network: Optional[NetworkOutput] = None
    network_s: float = 0.0
    radar_yaw: bool = False


class GraphStep:
    """The ISAM2 graph of the engine, segment by segment.

    Args:
        graph_cfg: graph settings (the solver is ISAM2).
        gravity_mps2: gravity magnitude of the preintegration (0 when ``acc_b`` excludes it).
        T_b_r: (4, 4) ``T_applanix_radar`` (for ``T_w_radar`` and its covariance).
        initial_vel_w: the first state's velocity [m/s], or None (from the first relative pose).
        timing_history: how many per-frame timings :attr:`timings` keeps.
    """

    def __init__(self, graph_cfg: GraphConfig, gravity_mps2: float, T_b_r: np.ndarray,
                 initial_vel_w: Optional[tuple[float, float, float]], timing_history: int) -> None:
        self.graph_cfg = graph_cfg
        self.gravity_mps2 = gravity_mps2
        self.T_b_r = T_b_r
        self.initial_vel_w = initial_vel_w
        self.timings: dict[str, deque] = {"network_s": deque(maxlen=timing_history),
                                          "graph_s": deque(maxlen=timing_history)}
        self.clear()

    def clear(self) -> None:
        """No graph, no segment, no estimate (the timings are kept)."""
        self.smoother: Optional[IncrementalSmoother] = None
        self.closed: list[SmootherResult] = []  # each segment closed by a graph restart
        self.latest: Optional[PoseEstimate] = None
        self.n_states = 0
        self.gnss_rejected = 0  # fixes the smoother's innovation gate kept out (graphs/gnss_gate.py)

    @property
    def started(self) -> bool:
        return self.smoother is not None

    def segments(self) -> list[SmootherResult]:
        """The closed segments, then the current one (full ISAM2)."""
        return self.closed + ([self.smoother.result()] if self.smoother is not None else [])

    def start(self, t_us: int, T_w_b0: np.ndarray, first: RelativePoseMeasurement) -> PoseEstimate:
        """A new graph: the prior state at ``t_us`` (``T_w_b0``, velocity from ``first``)."""
        if self.initial_vel_w is not None:
            init = InitialState.make(t_us, T_w_b0, np.asarray(self.initial_vel_w, float))
        else:
            init = initial_state(t_us, T_w_b0, first, self.graph_cfg)
        try:
            self.smoother = IncrementalSmoother(self.graph_cfg, self.gravity_mps2, init, use_imu=True)
        except ValueError as err:
            raise GraphError(f"Estimator: initial state at t={t_us} us: {err}") from err
        res = self.smoother.result()
        est = StateEstimate(int(res.t_us[0]), res.T_w_b[0], res.vel_w[0], res.bias[0],
                            res.cov_rot_trans[0])
        return self._record(est, None, 0, 0.0, initial=True)

    def add(self, step: StateInput) -> PoseEstimate:
        """One new state from ``step``'s measurements."""
        t_start = time.perf_counter()
        n_rejected = self.smoother.gnss_gate.n_rejected
        try:
            est = self.smoother.add_state(step.t_us, step.measurement, step.imu, step.gnss)
        except ValueError as err:
            raise GraphError(f"Estimator: state at t={step.t_us} us: {err}") from err
        rejected = self.smoother.gnss_gate.n_rejected - n_rejected
        if rejected and not self.gnss_rejected:
            log.warning("GNSS fix at t=%d us rejected by the innovation gate; later rejections are "
                        "counted in Estimator.gnss_rejected", step.gnss[0].t_us)
        self.gnss_rejected += rejected
        graph_s = time.perf_counter() - t_start
        if step.network is not None:
            self.timings["network_s"].append(step.network_s)
        self.timings["graph_s"].append(graph_s)
        return self._record(est, step, len(step.gnss) - rejected, graph_s)

    def restart(self, t0_us: int, t1_us: int) -> np.ndarray:
        """Radar and IMU both missing over ``[t0, t1]``: nothing constrains the motion there, so
        the graph closes its segment; returns the pose the next one starts from (the latest
        estimate moved at constant velocity to ``t1``)."""
        last = self.latest
        T = last.T_w_b.copy()
        if np.all(np.isfinite(last.vel_w)):
            T[:3, 3] += last.vel_w * (t1_us - last.t_us) / US_PER_S
        log.warning("radar gap and IMU gap over [%d, %d] us: no measurement of the motion; the "
                    "graph restarts at the next frame from the latest estimate (constant velocity)",
                    t0_us, t1_us)
        self.closed.append(self.smoother.result())
        self.smoother = None
        return T

    def _record(self, est: StateEstimate, step: Optional[StateInput], n_gnss: int, graph_s: float,
                initial: bool = False) -> PoseEstimate:
        T_w_r = est.T_w_b @ self.T_b_r
        cov_r = np.full((6, 6), np.nan)
        if np.all(np.isfinite(est.cov_rot_trans)):
            Ad = adjoint(inverse(self.T_b_r))  # body-frame tangent -> radar-frame tangent
            try:
                cov_r = tangent_cov_to_network(pose_to_vec(T_w_r), Ad @ est.cov_rot_trans @ Ad.T)
            except GraphError as err:  # gimbal lock of the radar's Euler angles: not for cars
                log.debug("no [t, rpy] covariance at t=%d us: %s", est.t_us, err)
        net = step.network if step is not None else None
        pose, cov, cam_ok, masks = net if net is not None else (None, None, False, None)
        rec = PoseEstimate(
            t_us=int(est.t_us), T_w_b=est.T_w_b, T_w_radar=T_w_r, vel_w=est.vel_w, bias=est.bias,
            cov_rot_trans=est.cov_rot_trans, cov_t_rpy_radar=cov_r,
            rel_pose_radar=pose, rel_cov_t_rpy_radar=cov, used_radar=net is not None,
            used_camera=bool(cam_ok), used_imu=bool(step is not None and step.used_imu),
            n_gnss=n_gnss, network_s=step.network_s if step is not None else 0.0,
            graph_s=graph_s, initial=initial, rel_masks=masks,
            radar_yaw=bool(step is not None and step.radar_yaw))
        self.latest = rec
        self.n_states += 1
        return rec
