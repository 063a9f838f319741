"""Network relative poses + IMU (+ GNSS) -> GTSAM smoother -> trajectories, in one place.

Used by ``hybrid run-sequence``, ``hybrid evaluate`` and the graph tests with the
perturbed-ground-truth source. All trajectories come out in the radar frame at the radar
stamps (the frame the network predicts in and the KITTI metric is computed in).
"""
from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass

import numpy as np

from graphs.config import GraphConfig, SolverKind
from graphs.factors import learned_covariance
from graphs.smoother import InitialState, run_smoother
from graphs.types import GnssFix, ImuSamples, RelativePoseMeasurement, SmootherResult
from hybrid.bridge import network_to_measurement, swap_blocks
from hybrid.constants import GRAVITY_MPS2, US_PER_S
from hybrid.data.calib import Calibration
from hybrid.data.config import DataConfig, PoseFrame
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import GraphError
from hybrid.geometry import inverse, se3_log
from hybrid.engine.inference import compose_open_loop, ground_truth_trajectory
from hybrid.engine.sources import RelativePoses
from hybrid.trajectory import Trajectory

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


@dataclass
class SmoothingOutput:
    """Everything a run produces, in the radar frame at the radar stamps (in the ground truth's
    world where there is one)."""

    ground_truth: Trajectory | None  # None without ground-truth poses
    open_loop: Trajectory
    smoothed: Trajectory
    smoothed_result: SmootherResult  # body frame, with marginals [rot, trans]
    graph_seconds: float
    gnss_fixes: list[GnssFix]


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
    (``R_w_b0 t_01 / dt``; no ground-truth velocity is used). Shared by :func:`smooth` and the
    streaming :class:`hybrid.engine.estimator.Estimator`.

    The velocity prior is as uncertain as that relative pose: its translation sigma (largest
    axis, as the graph uses the covariance) over ``dt``, with ``graph.prior_vel_sigma_mps``
    added in quadrature for the mean-vs-instant difference, at most
    ``MAX_INITIAL_VEL_SIGMA_MPS``. A network's first frame can be
    metres off (it has no history yet); a fixed 0.1 m/s prior on it forced the graph to explain
    the error with an accelerometer bias and drifted the speed of a whole drive.
    """
    dt_s = (first.t1_us - first.t0_us) / US_PER_S
    vel0 = T_w_b0[:3, :3] @ first.T_i_j[:3, 3] / dt_s
    cov_trans = learned_covariance(first.cov_rot_trans, graph_cfg)[3:, 3:]
    sigma = float(np.sqrt(np.max(np.linalg.eigvalsh(cov_trans)) / dt_s**2 + graph_cfg.prior_vel_sigma_mps**2))
    return InitialState.make(int(t_us), T_w_b0, vel0, vel_sigma_mps=min(sigma, MAX_INITIAL_VEL_SIGMA_MPS))


def body_measurements(rel: RelativePoses, sequence: BoreasSequence, data_cfg: DataConfig
                      ) -> list[RelativePoseMeasurement]:
    """Per-frame network outputs -> body-frame GTSAM measurements (through hybrid.bridge)."""
    T_b_r = pose_frame_extrinsic(sequence.calib, data_cfg)
    out = []
    for k, f in enumerate(rel.frames):
        out.append(network_to_measurement(rel.pose[k], rel.cov[k], T_b_r, f.t0_us, f.t1_us))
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


def _graph_config(cfg: GraphConfig, sequence: BoreasSequence, mode: str, gnss: GnssOptions | None
                  ) -> GraphConfig:
    changes = {"solver": SolverKind(mode)}
    if gnss is not None and not gnss.derive and sequence.gnss() is not None:
        # A simulated sequence records its antenna lever arm; real files state it in calib docs.
        arm = (sequence.metadata.get("gnss", {}) or {}).get("lever_arm_b_m")
        if arm is not None:
            changes["gnss_lever_arm_m"] = tuple(float(a) for a in arm)
    return dataclasses.replace(cfg, **changes)


def state_stamps(frames) -> np.ndarray:
    """The sorted unique scan stamps ``t0_us`` / ``t1_us`` of the frames [µs, int64]: one graph
    state (and one trajectory pose) per stamp."""
    return np.unique(np.array([f.t0_us for f in frames] + [f.t1_us for f in frames], dtype=np.int64))


def truth_and_open_loop(sequence: BoreasSequence, rel: RelativePoses, T_w_b0: np.ndarray | None = None
                        ) -> tuple[Trajectory | None, Trajectory]:
    """Ground truth at the states' stamps (None without ``applanix/radar_poses.csv``), and the
    relative poses composed from ``T_w_b0`` (default identity; the open-loop trajectory, radar
    frame) moved rigidly into the ground truth's world when there is one (evaluation only)."""
    T_b_r = sequence.calib.T_applanix_radar
    T_w_b0 = np.eye(4) if T_w_b0 is None else T_w_b0
    open_loop = compose_open_loop(rel.frames, rel.pose, T_w_0=T_w_b0 @ T_b_r)
    if not sequence.has_poses("radar"):
        return None, open_loop
    gt = ground_truth_trajectory(sequence, state_stamps(rel.frames), "radar")
    A = gt.T_world_sensor[0] @ inverse(T_b_r) @ inverse(T_w_b0)
    return gt, Trajectory(t_us=open_loop.t_us, T_world_sensor=A @ open_loop.T_world_sensor)


def smooth(sequence: BoreasSequence, rel: RelativePoses, data_cfg: DataConfig,
           graph_cfg: GraphConfig, mode: str = "batch", gnss: GnssOptions | None = None,
           use_imu: bool = True, initial: str | None = None) -> SmoothingOutput:
    """Open-loop composition and factor-graph smoothing of one sequence's relative poses (the
    classical baselines and the perturbed-ground-truth source; networks go through
    :mod:`hybrid.engine.replay`, which smooths its measurements the same way).

    The first pose is ``initial`` (:func:`hybrid.engine.initial_pose.initial_pose`; identity
    by default, the first GNSS fix with GNSS). Where ground truth exists, the result is moved
    rigidly into its world for evaluation (a GNSS run is in ENU already).
    """
    from hybrid.engine.initial_pose import gnss_start_graph, initial_pose

    frames = rel.frames
    stamps = state_stamps(frames)
    T_b_r = sequence.calib.T_applanix_radar
    meas = body_measurements(rel, sequence, data_cfg)
    imu, gravity = imu_samples(sequence) if use_imu else (None, GRAVITY_MPS2)
    fixes = gnss_fixes(sequence, gnss) if gnss is not None else []
    # Fixes before the first / after the last radar state have no state interval to attach to.
    fixes = [f for f in fixes if stamps[0] <= f.t_us <= stamps[-1]]
    cfg = _graph_config(graph_cfg, sequence, mode, gnss)
    start = initial or ("gnss" if fixes else None)
    T_w_b0 = initial_pose(start, fixes, cfg.gnss_lever_arm_m)
    if fixes and start == "gnss":
        cfg = gnss_start_graph(cfg, fixes)
    init = initial_state(int(stamps[0]), T_w_b0, meas[0], cfg)
    n_gaps = len(stamps) - 1 - len(frames)
    if n_gaps:
        log.warning("%s: %d radar interval(s) without a network relative pose: propagated with "
                    "the IMU only", sequence.name, n_gaps)
    t_start = time.perf_counter()
    try:
        result = run_smoother(stamps, meas, imu, fixes, init, cfg, gravity)
    except ValueError as err:
        raise GraphError(f"{sequence.name}: smoothing failed: {err}") from err
    graph_seconds = time.perf_counter() - t_start
    gt, open_loop = truth_and_open_loop(sequence, rel, T_w_b0)
    if gt is not None and not fixes:
        result = move_result(result, gt.T_world_sensor[0] @ inverse(T_b_r) @ inverse(T_w_b0))
    smoothed = Trajectory(t_us=result.t_us, T_world_sensor=result.T_w_b @ T_b_r)
    return SmoothingOutput(ground_truth=gt, open_loop=open_loop, smoothed=smoothed,
                           smoothed_result=result, graph_seconds=graph_seconds, gnss_fixes=fixes)


def move_result(result: SmootherResult, A: np.ndarray) -> SmootherResult:
    """The states seen from another world frame: ``T_w'_b = A T_w_b``, ``v_w' = R_A v_w``; the
    marginals are body-frame (right perturbation) and stay as they are."""
    return SmootherResult(result.t_us, A @ result.T_w_b, result.vel_w @ A[:3, :3].T, result.bias,
                          result.cov_rot_trans)


def pose_errors(result: SmootherResult, gt_body: np.ndarray, skip_first: int = 1
                ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(e_k, Σ_k)`` per state with a finite marginal: ``e = Log(T_est^-1 T_gt)`` in GTSAM's
    tangent order ``[rot, trans]`` (body frame, matching the marginals). The first state (fixed
    by the prior) is skipped."""
    out = []
    for k in range(skip_first, len(result.t_us)):
        cov = result.cov_rot_trans[k]
        if np.all(np.isfinite(cov)):
            out.append((se3_log(inverse(result.T_w_b[k]) @ gt_body[k]), cov))
    return out


def pose_nees(result: SmootherResult, gt_body: np.ndarray, skip_first: int = 1) -> float:
    """Average NEES ``e^T Σ^-1 e`` of the marginal pose covariances against ground truth;
    consistent covariances give 6 (the dimension) on average."""
    vals = [float(e @ np.linalg.solve(cov, e)) for e, cov in pose_errors(result, gt_body, skip_first)]
    return float(np.mean(vals)) if vals else float("nan")


def _frame_errors(rel: RelativePoses, graph_cfg: GraphConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per frame ``e = pose - target`` (N, 6) in the network's ``[x, y, z, roll, pitch, yaw]``
    (angles wrapped to (-π, π]) and the covariance (N, 6, 6) the factor graph uses for it
    (``graph.learned_cov_scale`` and the sigma floors applied), in the same order."""
    target = np.stack([f.target for f in rel.frames])
    err = np.asarray(rel.pose, dtype=float) - target
    err[:, 3:] = (err[:, 3:] + np.pi) % (2 * np.pi) - np.pi
    covs = np.array([swap_blocks(learned_covariance(swap_blocks(cov), graph_cfg))
                     for cov in np.asarray(rel.cov, dtype=float)])
    return err, covs


def relative_pose_consistency(rel: RelativePoses, graph_cfg: GraphConfig) -> dict[str, float]:
    """Calibration of the per-frame relative-pose covariances themselves (the network's covariance
    head, or a baseline's fixed covariance), before any smoothing.

    Per frame ``e = pose - target`` in the network's order ``[x, y, z, roll, pitch, yaw]`` (angle
    differences wrapped to (-π, π]) against ``Σ``, the covariance as the factor graph uses it
    (``graph.learned_cov_scale`` and the sigma floors applied). Returns the average NEES
    ``e^T Σ^-1 e`` (6 when the covariances are right) and the fraction of components inside
    1σ / 2σ (0.683 / 0.954), as ``nees``, ``cov_1sigma``, ``cov_2sigma``.

    Unlike the smoothed NEES, which tests the marginals of whole trajectories (and so also whether
    frame errors are independent), this tests each frame's covariance alone.
    """
    undefined = {"nees": float("nan"), "cov_1sigma": float("nan"), "cov_2sigma": float("nan")}
    if not rel.frames:
        return undefined
    err, covs = _frame_errors(rel, graph_cfg)
    nees_vals, z = [], []
    for e, used in zip(err, covs):
        if not (np.all(np.isfinite(used)) and np.all(np.isfinite(e))):  # no target: no error
            continue
        try:
            nees_vals.append(float(e @ np.linalg.solve(used, e)))
        except np.linalg.LinAlgError:
            continue
        z.append(np.abs(e) / np.sqrt(np.diag(used)))
    if not nees_vals:
        return undefined
    z_all = np.concatenate(z)
    return {"nees": float(np.mean(nees_vals)), "cov_1sigma": float(np.mean(z_all <= 1.0)),
            "cov_2sigma": float(np.mean(z_all <= 2.0))}


ERROR_ACF_LAGS = 40  # frames (10 s at 4 Hz): the lags of frame_error_autocorrelation


def frame_error_autocorrelation(rel: RelativePoses, graph_cfg: GraphConfig,
                                max_lag: int = ERROR_ACF_LAGS) -> np.ndarray:
    """(max_lag,) autocorrelation of the normalised frame errors at lags 1..max_lag frames.

    ``u = e / σ`` per axis (``e`` and ``σ`` as in :func:`relative_pose_consistency`), not
    mean-removed (a persistent bias is a correlated error too), pairs taken only within runs of
    consecutive frames; ``sum u_k u_k+l / sum u_k^2`` per axis, then the mean over the 6 axes.
    NaN at lags with no pair. 0 everywhere for independent errors; what
    ``graph.learned_error_correlation`` models (see :func:`fit_correlated_errors`).
    """
    out = np.full(max_lag, np.nan)
    if not rel.frames:
        return out
    err, covs = _frame_errors(rel, graph_cfg)
    var = np.diagonal(covs, axis1=1, axis2=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(var > 0, err / np.sqrt(np.where(var > 0, var, 1.0)), np.nan)
    # run id per frame: a new run after a gap in the chain or at an unusable frame
    breaks = np.array([f.follows_gap for f in rel.frames])
    bad = ~np.all(np.isfinite(u), axis=1)
    run = np.cumsum(breaks | bad | np.r_[False, bad[:-1]])
    u[bad] = 0.0
    energy = np.sum(u**2, axis=0)
    if not np.all(energy > 0):
        return out
    for lag in range(1, max_lag + 1):
        if lag >= len(u):
            break
        same = (run[lag:] == run[:-lag]) & ~bad[lag:] & ~bad[:-lag]
        if not same.any():
            continue
        out[lag - 1] = float(np.mean(np.sum(u[lag:][same] * u[:-lag][same], axis=0) / energy))
    return out


def fit_correlated_errors(acf: np.ndarray, dt_s: float) -> tuple[float, float]:
    """``(c, tau_s)`` of the white + first-order Gauss-Markov error whose autocorrelation
    ``c exp(-l dt / tau)`` (lags l = 1..) is closest to ``acf`` in least squares: the
    ``graph.learned_error_correlation`` and ``learned_error_time_constant_s`` the data suggest.
    NaN lags are ignored; ``(0, nan)`` when the errors are not positively correlated."""
    acf = np.asarray(acf, dtype=float)
    lags = np.arange(1, acf.size + 1) * float(dt_s)
    ok = np.isfinite(acf)
    if not ok.any() or not np.nanmax(acf) > 0:
        return 0.0, float("nan")
    c = np.linspace(0.0, 0.99, 100)[:, None, None]
    tau = np.geomspace(0.05, 120.0, 200)[None, :, None]
    model = c * np.exp(-lags[ok][None, None, :] / tau)
    cost = np.sum((model - acf[ok][None, None, :]) ** 2, axis=2)
    i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
    return float(c[i, 0, 0]), float(tau[0, j, 0])
