"""Batch and incremental smoothers over poses X(k), velocities V(k) and IMU biases B(k).

One state per stamp (a radar scan, 4 Hz in Boreas). Between consecutive states the graph holds
the learned relative pose (a between factor) and, when IMU data is used, a combined IMU factor;
GNSS fixes attach to the nearest state or interpolate between the two around them. The first
state has priors (pose, and velocity + bias with IMU). Without IMU (``use_imu=False``) only the
poses exist, and velocity and bias in the results are NaN. With
``graph.learned_error_correlation`` the learned relative poses also carry error states E(k)
(:class:`CorrelatedErrors`).

Building (``build_graph`` / ``IncrementalSmoother.add_state``), solving (``solve_batch``, the
ISAM2 update) and reporting (``result_from_values``) are separate.
"""
from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import Optional, Sequence

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, E, V, X

from graphs import factors
from graphs.config import BatchInit, GnssAttach, GraphConfig, RobustKernel, SolverKind
from graphs.gnss_gate import GnssGate, antenna_prediction
from graphs.imu import US_PER_S, make_bias, make_preintegration_params, preintegrate
from graphs.types import (GnssFix, ImuSamples, RelativePoseMeasurement, SmootherResult, StateEstimate,
                          check_finite, check_increasing, check_pose, check_shape)

logger = logging.getLogger(__name__)

STAMP_TOL_US = 1000  # a relative pose's stamps must match its states' stamps this closely [us]


@dataclass(frozen=True)
class InitialState:
    """The first state: ``T_w_b`` (4, 4), ``vel_w`` (3,) [m/s], ``bias`` (6,) ``[acc, gyro]``.

    ``vel_sigma_mps``: the sigma of the velocity prior when the caller knows how good ``vel_w``
    is (e.g. derived from a relative pose); None: ``graph.prior_vel_sigma_mps``.
    """

    t_us: int
    T_w_b: np.ndarray
    vel_w: np.ndarray
    bias: np.ndarray
    vel_sigma_mps: Optional[float] = None

    @staticmethod
    def make(t_us: int, T_w_b: np.ndarray, vel_w: Optional[np.ndarray] = None,
             bias: Optional[np.ndarray] = None, vel_sigma_mps: Optional[float] = None) -> "InitialState":
        T = check_pose("initial pose T_w_b", T_w_b)
        v = np.zeros(3) if vel_w is None else np.asarray(vel_w, dtype=float)
        b = np.zeros(6) if bias is None else np.asarray(bias, dtype=float)
        check_shape("initial vel_w [m/s]", v, (3,))
        check_shape("initial bias [acc m/s^2, gyro rad/s]", b, (6,))
        check_finite("initial vel_w [m/s]", v)
        check_finite("initial bias", b)
        if vel_sigma_mps is not None and not (np.isfinite(vel_sigma_mps) and vel_sigma_mps > 0):
            raise ValueError(f"initial velocity sigma: expected a finite number > 0 m/s, got {vel_sigma_mps}")
        return InitialState(int(t_us), T, v, b, None if vel_sigma_mps is None else float(vel_sigma_mps))


# ----------------------------------------------------------------------------------------------
# shared building blocks


def _gnss_sigma(fix: GnssFix, cfg: GraphConfig) -> np.ndarray:
    return fix.sigma_m if cfg.gnss_sigma_m is None else np.full(3, cfg.gnss_sigma_m)


def _gnss_prediction(fix: GnssFix, T_w_i: np.ndarray, T_w_j: np.ndarray, t_i_us: int, t_j_us: int,
                     cov_rot_trans: np.ndarray, cfg: GraphConfig) -> tuple[np.ndarray, np.ndarray]:
    """The antenna position the graph predicts at ``fix.t_us`` between states i and j (as
    :func:`_attach_gnss` attaches the fix) and its (3, 3) covariance from ``cov_rot_trans``."""
    if cfg.gnss_attach is GnssAttach.INTERPOLATED and t_j_us > t_i_us:
        alpha = (fix.t_us - t_i_us) / (t_j_us - t_i_us)
    else:  # nearest state
        alpha = 0.0 if fix.t_us - t_i_us <= t_j_us - fix.t_us else 1.0
    T_n = T_w_j if alpha >= 0.5 else T_w_i
    pos, cov = antenna_prediction(T_n, cov_rot_trans, np.asarray(cfg.gnss_lever_arm_m, dtype=float))
    return pos + (1.0 - alpha) * T_w_i[:3, 3] + alpha * T_w_j[:3, 3] - T_n[:3, 3], cov


def _gate_gnss_posterior(gnss: Sequence[GnssFix], t_us: np.ndarray, result: SmootherResult,
                         cfg: GraphConfig) -> tuple[list[GnssFix], GnssGate]:
    """Gate each fix against a solved trajectory and its marginals (the batch route that has
    no ISAM2 pass to predict from)."""
    gate = GnssGate(cfg.gnss_gate_chi2, cfg.gnss_gate_max_consecutive)
    kept = []
    for fix in sorted(gnss, key=lambda f: f.t_us):
        if t_us.size == 1:
            i, j = 0, 0
        else:
            i = min(max(int(np.searchsorted(t_us, fix.t_us, side="right")) - 1, 0), t_us.size - 2)
            j = i + 1
        cov = result.cov_rot_trans[j]
        pos, P = _gnss_prediction(fix, result.T_w_b[i], result.T_w_b[j], int(t_us[i]), int(t_us[j]),
                                  cov if np.all(np.isfinite(cov)) else np.zeros((6, 6)), cfg)
        if gate.test(fix, pos, P, _gnss_sigma(fix, cfg)):
            kept.append(fix)
    return kept, gate


def _attach_gnss(graph: gtsam.NonlinearFactorGraph, fix: GnssFix, i: int, t_i_us: int,
                 t_j_us: int, cfg: GraphConfig, kernel: RobustKernel = RobustKernel.NONE) -> bool:
    """Attach ``fix`` (with ``t_i_us <= fix.t_us <= t_j_us``) to state i, j = i + 1 or both.

    Returns False (and logs) when ``nearest_state`` finds no state within ``gnss_max_offset_s``.
    """
    arm = np.asarray(cfg.gnss_lever_arm_m, dtype=float)
    sigma = _gnss_sigma(fix, cfg)
    if cfg.gnss_attach is GnssAttach.INTERPOLATED and t_j_us > t_i_us:
        alpha = (fix.t_us - t_i_us) / (t_j_us - t_i_us)
        factors.add_gnss_interpolated(graph, i, i + 1, alpha, fix.pos_enu, sigma, arm, kernel)
        return True
    before_us, after_us = fix.t_us - t_i_us, t_j_us - fix.t_us
    k, dt_us = (i, before_us) if before_us <= after_us else (i + 1, after_us)
    if dt_us > cfg.gnss_max_offset_s * US_PER_S:
        logger.debug("GNSS fix at t=%d us is %.3f s from the nearest state (max %.3f s): skipped",
                       fix.t_us, dt_us / US_PER_S, cfg.gnss_max_offset_s)
        return False
    factors.add_gnss(graph, k, fix.pos_enu, sigma, arm, kernel)
    return True


def _add_first_state(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, init: InitialState,
                     cfg: GraphConfig, use_imu: bool) -> None:
    factors.add_pose_prior(graph, 0, init.T_w_b, factors.pose_prior_sigmas(cfg, use_imu))
    values.insert(X(0), gtsam.Pose3(init.T_w_b))
    if use_imu:
        vel_sigma = cfg.prior_vel_sigma_mps if init.vel_sigma_mps is None else init.vel_sigma_mps
        factors.add_velocity_prior(graph, 0, init.vel_w, vel_sigma)
        factors.add_bias_prior(graph, 0, init.bias, factors.bias_prior_sigmas(cfg))
        values.insert(V(0), init.vel_w)
        values.insert(B(0), make_bias(init.bias))


def _imu_for_interval(imu: Optional[ImuSamples], t0_us: int, t1_us: int, bias: gtsam.imuBias.ConstantBias,
                      params: gtsam.PreintegrationCombinedParams,
                      cfg: GraphConfig) -> Optional[gtsam.PreintegratedCombinedMeasurements]:
    """Preintegrated IMU over [t0, t1], or None where the samples do not cover it (logged at
    debug level; the callers count such intervals and warn once, :func:`_warn_imu_gaps`)."""
    if imu is None:
        return None
    try:
        return preintegrate(imu.slice_us(t0_us, t1_us), t0_us, t1_us, bias, params,
                            max_gap_us=int(cfg.imu_max_gap_s * US_PER_S))
    except ValueError as err:
        logger.debug("no IMU factor for [%d, %d] us (%s): bridged", t0_us, t1_us, err)
        return None


def _warn_imu_gaps(bridged: list[tuple[int, int]], n_intervals: int, cfg: GraphConfig) -> None:
    """One warning for all the intervals without IMU data, with their count and extent."""
    if not bridged:
        return
    runs = 1 + sum(1 for (_, b), (c, _) in zip(bridged, bridged[1:]) if c != b)
    logger.warning("IMU: %d of %d state intervals (%d gap(s), first [%d, %d] us) have no IMU data "
                   "(gaps > %.3f s): velocity and bias bridged by random walks", len(bridged),
                   n_intervals, runs, bridged[0][0], bridged[0][1], cfg.imu_max_gap_s)


class CorrelatedErrors:
    """The chain of correlated learned-pose errors ``E(k)`` (``graph.learned_error_correlation``).

    Each relative pose ending at state j gets a white between factor with ``(1 - c) S`` and the
    error state ``E(j)``, linked to the previous one by ``phi = exp(-dt / tau)`` over the time
    between them (an interval without relative pose just lengthens that time); the first, or
    one whose predecessor has left a fixed-lag window or measured what it did not (its rotation:
    ``rotation_measured``), starts with the prior ``N(0, c S)``. (Chained to an unmeasured
    rotation's error, whose ``S`` is 1 rad, a measured rotation's error would be free to take
    any value and the measurement would constrain nothing.)
    """

    def __init__(self, cfg: GraphConfig, use_imu: bool = True) -> None:
        self.cfg = cfg
        self.use_imu = use_imu
        self.last: Optional[tuple[int, int, bool]] = None  # (state, t_us, rotation_measured) of the latest E
        self.states: set[int] = set()

    def add(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, i: int, j: int, t_j_us: int,
            rel: RelativePoseMeasurement, max_link_s: float = math.inf) -> None:
        cfg, c = self.cfg, self.cfg.learned_error_correlation
        cov = factors.learned_covariance(rel.cov_rot_trans, cfg, self.use_imu, rel.rotation_measured, rel.planar)
        factors.add_between_correlated(graph, i, j, rel.T_i_j, (1.0 - c) * cov, cfg.robust_kernel, cfg.robust_k)
        gap_s = math.inf if self.last is None else (t_j_us - self.last[1]) / US_PER_S
        if self.last is not None and gap_s <= max_link_s and self.last[2] == rel.rotation_measured:
            phi = math.exp(-gap_s / cfg.learned_error_time_constant_s)
            factors.add_error_chain(graph, self.last[0], j, phi, (1.0 - phi * phi) * c * cov)
        else:
            factors.add_error_prior(graph, j, c * cov)
        values.insert(E(j), np.zeros(6))
        self.last = (j, int(t_j_us), bool(rel.rotation_measured))
        self.states.add(j)


def _add_interval(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, i: int, j: int, t_j_us: int,
                  dt_s: float, rel: Optional[RelativePoseMeasurement],
                  pim: Optional[gtsam.PreintegratedCombinedMeasurements], cfg: GraphConfig,
                  use_imu: bool, errors: Optional[CorrelatedErrors], max_link_s: float = math.inf) -> None:
    """Factors between consecutive states i and j: learned relative pose, IMU (or its bridge).

    ``errors`` (when the learned errors are modelled as correlated) adds the relative pose with
    its error state ``E(j)`` (inserted into ``values``); else it is a plain between factor.
    """
    if rel is not None and errors is not None:
        errors.add(graph, values, i, j, t_j_us, rel, max_link_s)
    elif rel is not None:
        factors.add_between(graph, i, j, rel.T_i_j, factors.learned_covariance(rel.cov_rot_trans, cfg, use_imu, rel.rotation_measured, rel.planar),
                            cfg.robust_kernel, cfg.robust_k)
    if use_imu:
        if pim is not None:
            factors.add_imu(graph, i, j, pim)
        else:
            factors.add_imu_gap(graph, i, j, dt_s, cfg)


def _predict(T_w_i: np.ndarray, vel_w_i: np.ndarray, bias_i: gtsam.imuBias.ConstantBias,
             dt_s: float, rel: Optional[RelativePoseMeasurement],
             pim: Optional[gtsam.PreintegratedCombinedMeasurements],
             prefer_imu_velocity: bool) -> tuple[np.ndarray, np.ndarray]:
    """Initial guess of the next state: pose from the relative pose, else the IMU prediction.

    Velocity: the IMU prediction when ``prefer_imu_velocity`` (good when state i is itself an
    estimate), else the finite difference of the composed positions (drift-free in batch init).
    """
    nav = pim.predict(gtsam.NavState(gtsam.Pose3(T_w_i), vel_w_i), bias_i) if pim is not None else None
    if rel is not None:
        T_w_j = T_w_i @ rel.T_i_j
        if nav is not None and prefer_imu_velocity:
            vel_w_j = np.asarray(nav.velocity(), dtype=float)
        else:
            vel_w_j = (T_w_j[:3, 3] - T_w_i[:3, 3]) / dt_s
    elif nav is not None:
        T_w_j = nav.pose().matrix()
        vel_w_j = np.asarray(nav.velocity(), dtype=float)
    else:
        T_w_j, vel_w_j = T_w_i.copy(), vel_w_i.copy()
    return T_w_j, vel_w_j


def _state_stamps(t_us: np.ndarray) -> np.ndarray:
    t = np.asarray(t_us)
    check_shape("state t_us", t, (-1,))
    if t.size < 1:
        raise ValueError("state t_us: expected at least 1 state stamp, got 0")
    t = t.astype(np.int64)
    check_increasing("state t_us", t)
    return t


def _match_relative(t_us: np.ndarray, rel_poses: Sequence[RelativePoseMeasurement]
                    ) -> dict[tuple[int, int], RelativePoseMeasurement]:
    """Index relative poses by their (i, j) states (given, or found by stamp)."""
    out: dict[tuple[int, int], RelativePoseMeasurement] = {}
    for n, rel in enumerate(rel_poses):
        if rel.i is not None:
            i, j = int(rel.i), int(rel.j)
            if j >= t_us.size:
                raise ValueError(f"relative pose #{n}: state index j={j} out of range for {t_us.size} states")
        else:
            i = int(np.argmin(np.abs(t_us - rel.t0_us)))
            j = int(np.argmin(np.abs(t_us - rel.t1_us)))
        off = max(abs(int(t_us[i]) - rel.t0_us), abs(int(t_us[j]) - rel.t1_us))
        if off > STAMP_TOL_US or j <= i:
            raise ValueError(f"relative pose #{n} [{rel.t0_us}, {rel.t1_us}] us: no matching states "
                             f"(nearest states {i}, {j} are {off} us off, max {STAMP_TOL_US} us)")
        if (i, j) in out:
            raise ValueError(f"relative pose #{n}: a second measurement between states {i} and {j}")
        out[(i, j)] = rel
    return out


# ----------------------------------------------------------------------------------------------
# batch


def build_graph(t_us: np.ndarray, rel_poses: Sequence[RelativePoseMeasurement], imu: Optional[ImuSamples],
                gnss: Sequence[GnssFix], init: InitialState, cfg: GraphConfig,
                gravity_mps2: float, gnss_kernel: RobustKernel = RobustKernel.NONE,
                quiet: bool = False) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """The whole-sequence graph and its initial values.

    Args:
        t_us: (N,) strictly increasing state stamps [us]; ``t_us[0] == init.t_us``.
        rel_poses: relative poses, matched to states by index or by stamp.
        imu: body-frame IMU samples covering the sequence, or None (poses only).
        gnss: fixes; those outside ``[t_us[0], t_us[-1]]`` are skipped.
        gnss_kernel: M-estimator on the GNSS factors (the batch posterior gate's first solve).
        quiet: no IMU-gap warning (a rebuild of a graph already reported).
    Raises:
        ValueError: inconsistent stamps, a state with neither relative pose nor IMU, bad values.
    """
    t_us = _state_stamps(t_us)
    if abs(int(t_us[0]) - init.t_us) > STAMP_TOL_US:
        raise ValueError(f"initial state at t={init.t_us} us does not match the first state stamp "
                         f"t={int(t_us[0])} us")
    use_imu = imu is not None
    rel_by_ij = _match_relative(t_us, rel_poses)
    params = make_preintegration_params(cfg, gravity_mps2) if use_imu else None
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    _add_first_state(graph, values, init, cfg, use_imu)
    errors = CorrelatedErrors(cfg, use_imu) if cfg.learned_error_correlation > 0 else None
    T_w, vel_w, bias = init.T_w_b, init.vel_w, make_bias(init.bias)
    pos_w = [init.T_w_b[:3, 3]]
    vel_guess: list[np.ndarray] = [init.vel_w]
    composed = np.zeros(t_us.size, dtype=bool)  # state j's pose came from a relative pose
    T_init = [init.T_w_b]
    # Relative poses that skip states (skipped frames, loop closures), by their later state.
    skipping = [(i, j, rel) for (i, j), rel in rel_by_ij.items() if j != i + 1]
    reaching: dict[int, tuple[int, RelativePoseMeasurement]] = {}
    for i, j, rel in skipping:
        reaching.setdefault(j, (i, rel))
    bridged: list[tuple[int, int]] = []  # intervals without IMU data
    for j in range(1, t_us.size):
        i = j - 1
        dt_s = (t_us[j] - t_us[i]) / US_PER_S
        rel = rel_by_ij.get((i, j))
        pim = _imu_for_interval(imu, int(t_us[i]), int(t_us[j]), bias, params, cfg) if use_imu else None
        if use_imu and pim is None:
            bridged.append((int(t_us[i]), int(t_us[j])))
        if rel is None and pim is None and j not in reaching:
            raise ValueError(f"state {j} at t={int(t_us[j])} us has neither a relative pose nor IMU data")
        _add_interval(graph, values, i, j, int(t_us[j]), dt_s, rel, pim, cfg, use_imu, errors)
        T_w, vel_w = _predict(T_w, vel_w, bias, dt_s, rel, pim, prefer_imu_velocity=False)
        if rel is None and pim is None:  # only a skipping relative pose reaches state j
            m, rel_mj = reaching[j]
            T_w = T_init[m] @ rel_mj.T_i_j
        T_init.append(T_w)
        values.insert(X(j), gtsam.Pose3(T_w))
        pos_w.append(T_w[:3, 3])
        vel_guess.append(vel_w)
        composed[j] = rel is not None
    if not quiet:
        _warn_imu_gaps(bridged, t_us.size - 1, cfg)
    if use_imu:
        # Velocity guesses: central differences of the composed positions where both
        # neighbours are composed (second order; LM converges in a few iterations from there).
        if t_us.size > 2:
            central = np.gradient(np.array(pos_w), t_us / US_PER_S, axis=0)
            for j in range(1, t_us.size - 1):
                if composed[j] and composed[j + 1]:
                    vel_guess[j] = central[j]
        for j in range(1, t_us.size):
            values.insert(V(j), vel_guess[j])
            values.insert(B(j), make_bias(init.bias))
    for i, j, rel in skipping:
        factors.add_between(graph, i, j, rel.T_i_j, factors.learned_covariance(rel.cov_rot_trans, cfg, use_imu, rel.rotation_measured, rel.planar),
                            cfg.robust_kernel, cfg.robust_k)
    for fix in gnss:
        if not t_us[0] <= fix.t_us <= t_us[-1]:
            logger.warning("GNSS fix at t=%d us outside the states [%d, %d] us: skipped",
                           fix.t_us, t_us[0], t_us[-1])
            continue
        i = min(max(int(np.searchsorted(t_us, fix.t_us, side="right")) - 1, 0), t_us.size - 2)
        if t_us.size == 1:
            factors.add_gnss(graph, 0, fix.pos_enu, _gnss_sigma(fix, cfg), np.asarray(cfg.gnss_lever_arm_m),
                             gnss_kernel)
        else:
            _attach_gnss(graph, fix, i, int(t_us[i]), int(t_us[i + 1]), cfg, gnss_kernel)
    return graph, values


def solve_batch(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, cfg: GraphConfig) -> gtsam.Values:
    """Levenberg-Marquardt over the whole graph."""
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(cfg.lm_max_iterations)
    params.setRelativeErrorTol(cfg.lm_relative_error_tol)
    params.setAbsoluteErrorTol(cfg.lm_absolute_error_tol)
    # QR, not Cholesky: long IMU chains are too ill-conditioned for Cholesky, which then rejects
    # steps and LM crawls (100 iterations, metres off) where QR converges in ~4 iterations.
    params.setLinearSolverType("MULTIFRONTAL_QR")
    # Badly inconsistent inputs (e.g. an untrained network's over-confident covariances against
    # the IMU) can need heavy damping for the first steps; GTSAM's default cap (1e5) then stops
    # LM at iteration 0 with the initial values.
    params.setlambdaUpperBound(1e12)
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    result = optimizer.optimize()
    logger.info("LM: %d iterations, error %.4g -> %.4g", optimizer.iterations(),
                graph.error(values), graph.error(result))
    return result


def marginal_pose_covariances(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values,
                              n_states: int) -> np.ndarray:
    """(N, 6, 6) marginal covariances of X(0..N-1) ``[rot, trans]`` at ``values``.

    Eliminates with QR, not ``gtsam.Marginals``' Cholesky: the IMU bias random walk between
    consecutive states is ~1e10 times stiffer than the drifting absolute position of a long
    odometry-only sequence, and Cholesky declares that (well-posed) system indeterminate.
    """
    bayes_tree = graph.linearize(values).eliminateMultifrontal(gtsam.Ordering.OrderingType.COLAMD,
                                                               gtsam.EliminateQR)
    try:
        return np.array([bayes_tree.marginalCovariance(X(k)) for k in range(n_states)])
    except RuntimeError:  # the tree's marginals eliminate its shortcuts by Cholesky: QR instead
        # (an IMU gap of a second or more: its velocities tied only to each other)
        return np.array([np.linalg.inv(bayes_tree.marginalFactor(X(k), gtsam.EliminateQR).information())
                         for k in range(n_states)])


def result_from_values(t_us: np.ndarray, values: gtsam.Values, use_imu: bool,
                       cov_rot_trans: Optional[np.ndarray]) -> SmootherResult:
    """Read the smoothed states into numpy; ``cov_rot_trans`` (N, 6, 6) or None (NaN)."""
    n = len(t_us)
    T = np.empty((n, 4, 4))
    vel = np.full((n, 3), np.nan)
    bias = np.full((n, 6), np.nan)
    cov = np.full((n, 6, 6), np.nan)
    for k in range(n):
        T[k] = values.atPose3(X(k)).matrix()
        if use_imu:
            vel[k] = values.atVector(V(k))
            bias[k] = values.atConstantBias(B(k)).vector()
    if cov_rot_trans is not None:
        cov[:] = cov_rot_trans
    return SmootherResult(np.asarray(t_us, dtype=np.int64), T, vel, bias, cov)


class BatchSmoother:
    """Whole-sequence Levenberg-Marquardt smoother with per-pose marginal covariances."""

    def __init__(self, cfg: GraphConfig, gravity_mps2: float) -> None:
        self.cfg = cfg
        self.gravity_mps2 = float(gravity_mps2)

    def solve(self, t_us: np.ndarray, rel_poses: Sequence[RelativePoseMeasurement],
              imu: Optional[ImuSamples], gnss: Sequence[GnssFix], init: InitialState) -> SmootherResult:
        """Build, optimise and report; see :func:`build_graph` for the arguments."""
        graph, values = build_graph(t_us, rel_poses, imu, gnss, init, self.cfg, self.gravity_mps2)
        kept, n_rejected = None, 0  # GNSS fixes the ISAM2 pass's innovation gate let through
        if self.cfg.batch_init is BatchInit.INCREMENTAL:
            values, kept, n_rejected = self._incremental_start(t_us, rel_poses, imu, gnss, init, values)
        gate = GnssGate(self.cfg.gnss_gate_chi2, self.cfg.gnss_gate_max_consecutive)
        posterior_gate = kept is None and len(gnss) > 0 and gate.enabled
        if n_rejected:  # the same variables, fewer GNSS factors
            graph, _ = build_graph(t_us, rel_poses, imu, kept, init, self.cfg, self.gravity_mps2, quiet=True)
        elif posterior_gate:  # a first solve whose GNSS factors an outlier cannot drag far
            graph, _ = build_graph(t_us, rel_poses, imu, gnss, init, self.cfg, self.gravity_mps2,
                                   gnss_kernel=RobustKernel.HUBER, quiet=True)
        result = solve_batch(graph, values, self.cfg)
        t_us = _state_stamps(t_us)
        need_cov = self.cfg.compute_covariances or posterior_gate
        cov = marginal_pose_covariances(graph, result, t_us.size) if need_cov else None
        out = result_from_values(t_us, result, imu is not None, cov)
        if posterior_gate:
            # No ISAM2 pass predicted the fixes: gate them against this solution, solve again.
            kept, gate = _gate_gnss_posterior(gnss, t_us, out, self.cfg)
            graph, _ = build_graph(t_us, rel_poses, imu, kept, init, self.cfg, self.gravity_mps2, quiet=True)
            result = solve_batch(graph, result, self.cfg)
            cov = marginal_pose_covariances(graph, result, t_us.size) if self.cfg.compute_covariances else None
            out = result_from_values(t_us, result, imu is not None, cov)
            gate.log_summary()
            n_rejected = gate.n_rejected
        return dataclasses.replace(out, gnss_rejected=n_rejected)

    def _incremental_start(self, t_us: np.ndarray, rel_poses: Sequence[RelativePoseMeasurement],
                           imu: Optional[ImuSamples], gnss: Sequence[GnssFix], init: InitialState,
                           composed: gtsam.Values) -> tuple[gtsam.Values, Optional[list[GnssFix]], int]:
        """Initial values from an ISAM2 pass over the same measurements, the GNSS fixes its
        innovation gate accepted and the number it rejected; ``composed`` (the open-loop start
        of :func:`build_graph`), None and 0 where the incremental route cannot run."""
        t_us = _state_stamps(t_us)
        rel_by_ij = _match_relative(t_us, rel_poses)
        if any(j != i + 1 for (i, j) in rel_by_ij):
            logger.info("batch_init=incremental: relative poses skip states; starting LM from the "
                        "composed relative poses")
            return composed, None, 0
        cfg = dataclasses.replace(self.cfg, solver=SolverKind.INCREMENTAL,
                                  fixed_lag_s=self.cfg.batch_init_lag_s, compute_covariances=False)
        kept: list[GnssFix] = []
        start = run_smoother(t_us, rel_poses, imu, gnss, init, cfg, self.gravity_mps2, accepted=kept)
        values = gtsam.Values()
        for k in range(t_us.size):
            values.insert(X(k), gtsam.Pose3(start.T_w_b[k]))
            if imu is not None:
                values.insert(V(k), start.vel_w[k])
                values.insert(B(k), make_bias(start.bias[k]))
            if composed.exists(E(k)):
                # Correlated-error state: its share c of the between error at the start poses
                # (the best E for those poses, chain aside), so the start is self-consistent.
                T_i_j = gtsam.Pose3(rel_by_ij[(k - 1, k)].T_i_j)
                d = T_i_j.localCoordinates(gtsam.Pose3(start.T_w_b[k - 1]).between(gtsam.Pose3(start.T_w_b[k])))
                values.insert(E(k), self.cfg.learned_error_correlation * np.asarray(d, dtype=float))
        if values.size() != composed.size():  # same variables as the graph, or LM cannot start
            raise ValueError(f"batch_init=incremental: {values.size()} initial values for a graph "
                             f"with {composed.size()} variables")
        return values, kept, start.gnss_rejected


# ----------------------------------------------------------------------------------------------
# incremental


class IncrementalSmoother:
    """ISAM2 smoother (or ISAM2 fixed-lag smoother when ``cfg.fixed_lag_s > 0``), one state at a time.

    ISAM2 takes one Gauss-Newton step per update, so each new state is initialised well: composed
    from the previous estimate and the relative pose, or predicted by the IMU when the relative
    pose is missing (IMU-only propagation).
    """

    def __init__(self, cfg: GraphConfig, gravity_mps2: float, init: InitialState,
                 use_imu: bool = True) -> None:
        self.cfg = cfg
        self.use_imu = bool(use_imu)
        self._params = make_preintegration_params(cfg, gravity_mps2) if use_imu else None
        isam_params = gtsam.ISAM2Params()
        isam_params.setRelinearizeThreshold(cfg.isam2_relinearize_threshold)
        isam_params.relinearizeSkip = cfg.isam2_relinearize_skip
        # QR: Cholesky fails on long IMU chains (see marginal_pose_covariances).
        isam_params.setFactorization("QR")
        self._lag = cfg.fixed_lag_s > 0.0
        if self._lag:
            self._backend = gtsam.IncrementalFixedLagSmoother(cfg.fixed_lag_s, isam_params)
        else:
            self._backend = gtsam.ISAM2(isam_params)
        self._t0_us = init.t_us
        self._t_us: list[int] = [init.t_us]
        self._T: list[np.ndarray] = [init.T_w_b]
        self._vel: list[np.ndarray] = [init.vel_w]
        self._bias: list[np.ndarray] = [init.bias]
        self._cov: list[np.ndarray] = [np.full((6, 6), np.nan)]
        self._errors = CorrelatedErrors(cfg, self.use_imu) if cfg.learned_error_correlation > 0 else None
        self.gnss_gate = GnssGate(cfg.gnss_gate_chi2, cfg.gnss_gate_max_consecutive)
        self.gnss_accepted: list[GnssFix] = []  # the fixes in the graph, in order
        self.imu_bridged: list[tuple[int, int]] = []  # intervals without IMU data [us]
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        _add_first_state(graph, values, init, cfg, self.use_imu)
        self._update(graph, values, 0)

    # -- internals -----------------------------------------------------------------------------

    def _keys(self, k: int) -> list[int]:
        keys = [X(k), V(k), B(k)] if self.use_imu else [X(k)]
        if self._errors is not None and k in self._errors.states:
            keys.append(E(k))
        return keys

    def _in_window(self, k: int) -> bool:
        if not self._lag:
            return True
        return (self._t_us[-1] - self._t_us[k]) / US_PER_S <= self.cfg.fixed_lag_s - 1e-6

    def _update(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, k: int) -> None:
        if self._lag:
            stamp_s = (self._t_us[k] - self._t0_us) / US_PER_S
            self._backend.update(graph, values, {key: stamp_s for key in self._keys(k)})
            for _ in range(self.cfg.isam2_extra_updates):
                self._backend.update()
        else:
            self._backend.update(graph, values)
            for _ in range(self.cfg.isam2_extra_updates):
                self._backend.update()
        # Fixed lag: refresh every state still in the window (it cannot be read once
        # marginalised). Full ISAM2: only the new one; result() reads the rest.
        k_lo = k
        while self._lag and k_lo > 0 and self._in_window(k_lo - 1):
            k_lo -= 1
        for m in range(k_lo, k + 1):
            self._read(m)
        if self.cfg.compute_covariances:
            self._cov[k] = self._backend.marginalCovariance(X(k))

    def _read(self, k: int) -> None:
        b = self._backend
        self._T[k] = b.calculateEstimatePose3(X(k)).matrix()
        if self.use_imu:
            self._vel[k] = np.asarray(b.calculateEstimateVector(V(k)), dtype=float)
            self._bias[k] = b.calculateEstimateConstantBias(B(k)).vector()

    def _estimate(self, k: int) -> StateEstimate:
        nan3, nan6 = np.full(3, np.nan), np.full(6, np.nan)
        return StateEstimate(self._t_us[k], self._T[k].copy(),
                             self._vel[k].copy() if self.use_imu else nan3,
                             self._bias[k].copy() if self.use_imu else nan6, self._cov[k].copy())

    # -- public --------------------------------------------------------------------------------

    @property
    def num_states(self) -> int:
        return len(self._t_us)

    def add_state(self, t_us: int, rel_pose: Optional[RelativePoseMeasurement] = None,
                  imu: Optional[ImuSamples] = None, gnss_fixes: Sequence[GnssFix] = ()) -> StateEstimate:
        """Add the state at ``t_us`` after the latest one and update the estimate.

        Args:
            t_us: stamp [us] of the new state, after the latest state's.
            rel_pose: relative pose latest -> new (body frame), or None (IMU-only propagation).
            imu: samples covering [latest, t_us] (more is fine), or None.
            gnss_fixes: fixes with stamps in [latest, t_us]; each is first tested against the
                state predicted without it (``gnss_gate``, :mod:`graphs.gnss_gate`).
        Returns:
            The new state's estimate and marginal pose covariance.
        Raises:
            ValueError: non-increasing stamp, mismatching relative-pose stamps, GNSS outside the
                interval, or a state with neither relative pose nor IMU.
        """
        t_us = int(t_us)
        i, t_i = len(self._t_us) - 1, self._t_us[-1]
        j = i + 1
        if t_us <= t_i:
            raise ValueError(f"add_state: expected t_us > latest state t={t_i} us, got {t_us} us")
        if rel_pose is not None:
            off = max(abs(rel_pose.t0_us - t_i), abs(rel_pose.t1_us - t_us))
            if off > STAMP_TOL_US:
                raise ValueError(f"add_state: relative pose [{rel_pose.t0_us}, {rel_pose.t1_us}] us does "
                                 f"not span the states [{t_i}, {t_us}] us (off by {off} us, max {STAMP_TOL_US})")
        for fix in gnss_fixes:
            if not t_i <= fix.t_us <= t_us:
                raise ValueError(f"add_state: GNSS fix at t={fix.t_us} us outside the new interval "
                                 f"[{t_i}, {t_us}] us")
        if imu is not None and not self.use_imu:
            raise ValueError("add_state: IMU samples given to a smoother built with use_imu=False")
        dt_s = (t_us - t_i) / US_PER_S
        bias_i = make_bias(self._bias[i]) if self.use_imu else None
        pim = _imu_for_interval(imu, t_i, t_us, bias_i, self._params, self.cfg) if self.use_imu else None
        if rel_pose is None and pim is None:
            raise ValueError(f"add_state: state at t={t_us} us has neither a relative pose nor IMU data")
        if self.use_imu and pim is None:
            self.imu_bridged.append((t_i, t_us))
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        # Fixed lag: an error state older than the window is marginalised; start a new chain.
        max_link_s = self.cfg.fixed_lag_s - 1e-6 if self._lag else math.inf
        _add_interval(graph, values, i, j, t_us, dt_s, rel_pose, pim, self.cfg, self.use_imu, self._errors,
                      max_link_s)
        T_w_j, vel_w_j = _predict(self._T[i], self._vel[i], bias_i, dt_s, rel_pose, pim,
                                  prefer_imu_velocity=True)
        values.insert(X(j), gtsam.Pose3(T_w_j))
        if self.use_imu:
            values.insert(V(j), vel_w_j)
            values.insert(B(j), bias_i)
        self._t_us.append(t_us)
        self._T.append(T_w_j)
        self._vel.append(vel_w_j)
        self._bias.append(self._bias[i].copy())
        self._cov.append(np.full((6, 6), np.nan))
        gated = bool(gnss_fixes) and self.gnss_gate.enabled
        if gated:
            # Predict state j without the fixes, test each against it, then add the accepted.
            self._update(graph, values, j)
            P_j = self._backend.marginalCovariance(X(j))
            kept = [f for f in gnss_fixes
                    if self.gnss_gate.test(f, *_gnss_prediction(f, self._T[i], self._T[j], t_i, t_us, P_j,
                                                                self.cfg), _gnss_sigma(f, self.cfg))]
            graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        else:
            kept = list(gnss_fixes)
        for fix in kept:
            if _attach_gnss(graph, fix, i, t_i, t_us, self.cfg):
                self.gnss_accepted.append(fix)
        if not gated or graph.size():
            self._update(graph, values, j)
        return self._estimate(j)

    def result(self) -> SmootherResult:
        """All states: smoothed (full ISAM2), or as last seen inside the window (fixed lag)."""
        n = len(self._t_us)
        for k in range(n):
            if self._in_window(k):
                self._read(k)
                if self.cfg.compute_covariances:
                    self._cov[k] = self._backend.marginalCovariance(X(k))
        vel = np.array(self._vel) if self.use_imu else np.full((n, 3), np.nan)
        bias = np.array(self._bias) if self.use_imu else np.full((n, 6), np.nan)
        return SmootherResult(np.array(self._t_us, dtype=np.int64), np.array(self._T), vel, bias,
                              np.array(self._cov))


def run_smoother(t_us: np.ndarray, rel_poses: Sequence[RelativePoseMeasurement], imu: Optional[ImuSamples],
                 gnss: Sequence[GnssFix], init: InitialState, cfg: GraphConfig,
                 gravity_mps2: float, accepted: Optional[list[GnssFix]] = None) -> SmootherResult:
    """Smooth a whole sequence with the solver chosen by ``cfg.solver``.

    The incremental route feeds the states in order; its relative poses must join consecutive
    states (a missing one means IMU-only propagation for that interval). ``accepted`` (a list)
    receives the GNSS fixes the incremental route's gate let into the graph.
    """
    if cfg.solver is SolverKind.BATCH:
        return BatchSmoother(cfg, gravity_mps2).solve(t_us, rel_poses, imu, gnss, init)
    t_us = _state_stamps(t_us)
    rel_by_ij = _match_relative(t_us, rel_poses)
    if any(j != i + 1 for (i, j) in rel_by_ij):
        raise ValueError("incremental smoother: relative poses must join consecutive states")
    if abs(int(t_us[0]) - init.t_us) > STAMP_TOL_US:
        raise ValueError(f"initial state at t={init.t_us} us does not match the first state stamp "
                         f"t={int(t_us[0])} us")
    gnss_sorted = sorted(gnss, key=lambda f: f.t_us)
    fix_t = np.array([f.t_us for f in gnss_sorted], dtype=np.int64)
    smoother = IncrementalSmoother(cfg, gravity_mps2, init, use_imu=imu is not None)
    for j in range(1, t_us.size):
        lo = int(np.searchsorted(fix_t, t_us[j - 1], side="left" if j == 1 else "right"))
        hi = int(np.searchsorted(fix_t, t_us[j], side="right"))
        smoother.add_state(int(t_us[j]), rel_by_ij.get((j - 1, j)), imu, gnss_sorted[lo:hi])
    if accepted is not None:  # the ISAM2 pass that starts a batch solve: the batch graph warns
        accepted.extend(smoother.gnss_accepted)
    else:
        _warn_imu_gaps(smoother.imu_bridged, t_us.size - 1, cfg)
    smoother.gnss_gate.log_summary()
    return dataclasses.replace(smoother.result(), gnss_rejected=smoother.gnss_gate.n_rejected)
