"""The factor-graph pieces of the engine: measurements, first state, GNSS fixes, the batch solve.

The streaming engine (:mod:`hybrid.engine.graph_step`) starts its ISAM2 graph with
:func:`initial_state`; :func:`smooth_measurements` is the one batch path over a sequence's
measurements (+ IMU, GNSS), used by ``run-sequence --mode batch`` on the replay's measurements
and by ``evaluate`` on any relative poses (:func:`hybrid.evaluation.smooth`).
"""
from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass

import numpy as np

from graphs.config import GraphConfig, SolverKind
from graphs.factors import scaled_covariance
from graphs.initial_state import InitialState
from graphs.smoother import run_smoother
from graphs.types import GnssFix, ImuSamples, RelativePoseMeasurement, SmootherResult
from hybrid.bridge import network_to_measurement
from hybrid.constants import GRAVITY_MPS2, US_PER_S
from hybrid.data.calib import Calibration
from hybrid.data.config import DataConfig, PoseFrame
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import GraphError
from hybrid.engine.sources import RelativePoses
from hybrid.geometry import inverse

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GnssOptions:
    """GNSS used by the smoother: the sequence's ``applanix/gnss.csv``, or fixes derived from
    the post-processed ground truth (real Boreas has no raw GNSS file) at ``rate_hz`` with
    white noise ``sigma_m`` per axis (seeded) when ``derive`` is set or the file is absent."""

    derive: bool = False
    rate_hz: float = 1.0
    sigma_m: float = 1.5
    seed: int = 0


def pose_frame_extrinsic(calib: Calibration, data_cfg: DataConfig) -> np.ndarray:
    """(4, 4) ``T_b_<pose_frame>``: the frame the network predicts in, seen from the body."""
    return calib.T_applanix_radar if data_cfg.pose_frame is PoseFrame.RADAR else np.eye(4)


# Cap of initial_state's first-velocity prior sigma: about one well-calibrated network frame's
# speed uncertainty (0.25 m per 0.25 s). Wider priors (an untrained network's, or covariances inflated by
# graph.learned_cov_scale) leave the first velocity and accelerometer bias so weakly tied that
# QR elimination calls them indeterminate (the tiny test drives with covariances x100 already
# at 2 m/s). Embedded default drive, smoothed t_err: 3.2 % with this cap, 5.0 % uncapped, 23.0 %
# with a fixed 0.1 m/s prior.
MAX_INITIAL_VEL_SIGMA_MPS = 1.0


def initial_state(t_us: int, T_w_b0: np.ndarray, first: RelativePoseMeasurement,
                  graph_cfg: GraphConfig) -> InitialState:
    """The smoother's first state: ``T_w_b0`` with the velocity of the first relative pose
    (``R_w_b0 t_01 / dt``; no ground-truth velocity is used). Shared by
    :func:`smooth_measurements` and the streaming :class:`hybrid.engine.estimator.Estimator`.

    The velocity prior is as uncertain as that relative pose: its translation sigma (largest
    axis, as the graph uses the covariance) over ``dt``, with ``graph.prior_vel_sigma_mps``
    added in quadrature for the mean-vs-instant difference, at most
    ``MAX_INITIAL_VEL_SIGMA_MPS``. A network's first frame can be
    metres off (it has no history yet); a fixed 0.1 m/s prior on it forced the graph to explain
    the error with an accelerometer bias and drifted the speed of a whole drive.
    """
    dt_s = (first.t1_us - first.t0_us) / US_PER_S
    vel0 = T_w_b0[:3, :3] @ first.T_i_j[:3, 3] / dt_s
    cov_trans = scaled_covariance(first.cov_rot_trans, graph_cfg)[3:, 3:]
    sigma = float(np.sqrt(np.max(np.linalg.eigvalsh(cov_trans)) / dt_s**2 + graph_cfg.prior_vel_sigma_mps**2))
    return InitialState.make(int(t_us), T_w_b0, vel0, vel_sigma_mps=min(sigma, MAX_INITIAL_VEL_SIGMA_MPS))


def body_measurements(rel: RelativePoses, sequence: BoreasSequence, data_cfg: DataConfig
                      ) -> list[RelativePoseMeasurement]:
    """Per-frame network outputs -> body-frame GTSAM measurements (through hybrid.bridge)."""
    T_b_r = pose_frame_extrinsic(sequence.calib, data_cfg)
    out = []
    for k, f in enumerate(rel.frames):
        out.append(network_to_measurement(rel.pose[k], rel.cov[k], T_b_r, f.t0_us, f.t1_us,
                                          **rel.measures_of(k)))
    return out


def imu_samples(sequence: BoreasSequence) -> tuple[ImuSamples, float]:
    """Body-frame IMU samples and the gravity magnitude the preintegration must use."""
    imu = sequence.imu_body()
    gravity = GRAVITY_MPS2 if imu.gravity_included else 0.0
    return ImuSamples(imu.t_us, imu.acc, imu.omega), gravity


def gnss_fixes(sequence: BoreasSequence, opts: GnssOptions) -> list[GnssFix]:
    """GNSS fixes for the smoother (see :class:`GnssOptions`)."""
    fixes = None if opts.derive else sequence.gnss()
    if fixes is not None:
        return [GnssFix(int(t), p, s) for t, p, s in zip(fixes.t_us, fixes.pos_enu,
                                                         fixes.sigma_enu_m)]
    # Derived from ground truth: the Applanix origin, so no lever arm applies.
    table = sequence.poses("radar")
    step = int(round(US_PER_S / opts.rate_hz))
    t = np.arange(int(table.t_us[0]), int(table.t_us[-1]), step, dtype=np.int64)
    T_enu_b = table.interpolate(t) @ inverse(sequence.calib.T_applanix_radar)
    rng = np.random.default_rng(opts.seed)
    pos = T_enu_b[:, :3, 3] + rng.normal(0.0, opts.sigma_m, (len(t), 3))
    log.info("GNSS: %d fixes derived from ground truth (%.1f Hz, sigma %.2f m)", len(t),
             opts.rate_hz, opts.sigma_m)
    return [GnssFix(int(ti), p, np.full(3, opts.sigma_m)) for ti, p in zip(t, pos)]


def sequence_graph_config(cfg: GraphConfig, sequence: BoreasSequence, file_gnss: bool = True
                          ) -> GraphConfig:
    """``cfg`` with the antenna lever arm the sequence records: a simulated sequence writes it
    in ``metadata.yaml`` (real files state it in calib docs). Only for fixes from the
    sequence's ``gnss.csv`` (``file_gnss``); fixes derived from ground truth are at the
    Applanix origin."""
    arm = (sequence.metadata.get("gnss", {}) or {}).get("lever_arm_b_m")
    if not file_gnss or arm is None or sequence.gnss() is None:
        return cfg
    return dataclasses.replace(cfg, gnss_lever_arm_m=tuple(float(a) for a in arm))


def fixes_in_span(fixes: list[GnssFix], stamps: np.ndarray) -> list[GnssFix]:
    """The fixes within the states' span: one before the first or after the last state has no
    state interval to attach to."""
    return [f for f in fixes if stamps[0] <= f.t_us <= stamps[-1]]


def state_stamps(frames) -> np.ndarray:
    """The sorted unique scan stamps ``t0_us`` / ``t1_us`` of the frames [µs, int64]: one graph
    state (and one trajectory pose) per stamp."""
    return np.unique(np.array([f.t0_us for f in frames] + [f.t1_us for f in frames], dtype=np.int64))


def smooth_measurements(name: str, stamps: np.ndarray, measurements: list[RelativePoseMeasurement],
                        imu: ImuSamples | None, fixes: list[GnssFix], T_w_b0: np.ndarray,
                        graph_cfg: GraphConfig, gravity_mps2: float,
                        solver: SolverKind = SolverKind.BATCH) -> tuple[SmootherResult, float]:
    """The smoother over one sequence's states at ``stamps`` (µs, sorted): the relative-pose
    ``measurements`` (body frame), the IMU (None: without), the GNSS ``fixes`` within the span,
    from the first state :func:`initial_state` (``T_w_b0``, velocity of the first measurement).
    ``solver`` batch: Levenberg-Marquardt (started as ``graph.batch_init`` says); incremental:
    ISAM2 over the same factors. Returns the result and the seconds it took.

    Raises:
        GraphError: the smoother failed (``name`` says which sequence).
    """
    init = initial_state(int(stamps[0]), T_w_b0, measurements[0], graph_cfg)
    cfg = dataclasses.replace(graph_cfg, solver=solver)
    fixes = fixes_in_span(fixes, stamps)
    t_start = time.perf_counter()
    try:
        res = run_smoother(stamps, measurements, imu, fixes, init, cfg, gravity_mps2)
    except ValueError as err:
        raise GraphError(f"{name}: {solver.value} smoothing failed: {err}") from err
    return res, time.perf_counter() - t_start


def move_result(result: SmootherResult, A: np.ndarray) -> SmootherResult:
    """The states seen from another world frame: ``T_w'_b = A T_w_b``, ``v_w' = R_A v_w``; the
    marginals are body-frame (right perturbation) and stay as they are."""
    return SmootherResult(result.t_us, A @ result.T_w_b, result.vel_w @ A[:3, :3].T, result.bias,
                          result.cov_rot_trans)
