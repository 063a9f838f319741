"""The batch smoother: the whole sequence's graph (:func:`build_graph`), Levenberg-Marquardt over
it (:func:`solve_batch`, started from an ISAM2 pass over the same factors or from the composed
relative poses, ``graph.batch_init``), the GNSS fixes gated against that start (or against a
Huber-robust first solve), and the marginal pose covariances."""
from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import Optional, Sequence

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, E, V, X

from graphs import factors
from graphs.config import BatchInit, GraphConfig, RobustKernel, SolverKind
from graphs.correlated_errors import CorrelatedErrors
from graphs.gnss_attach import attach_gnss, gate_gnss_posterior, gnss_sigma
from graphs.gnss_gate import GnssGate
from graphs.imu import US_PER_S, make_bias, make_preintegration_params
from graphs.incremental import run_incremental
from graphs.initial_state import InitialState
from graphs.intervals import (STAMP_TOL_US, add_first_state, add_interval, imu_for_interval, match_relative,
                              predict_next, state_stamps, warn_imu_gaps)
from graphs.types import GnssFix, ImuSamples, RelativePoseMeasurement, SmootherResult

logger = logging.getLogger(__name__)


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
    t_us = state_stamps(t_us)
    if abs(int(t_us[0]) - init.t_us) > STAMP_TOL_US:
        raise ValueError(f"initial state at t={init.t_us} us does not match the first state stamp "
                         f"t={int(t_us[0])} us")
    use_imu = imu is not None
    rel_by_ij = match_relative(t_us, rel_poses)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    add_first_state(graph, values, init, cfg, use_imu)
    # Relative poses that skip states (skipped frames, loop closures), by their later state.
    skipping = [(i, j, rel) for (i, j), rel in rel_by_ij.items() if j != i + 1]
    chain = _add_chain(graph, values, t_us, rel_by_ij, skipping, imu, init, cfg, gravity_mps2, quiet)
    if use_imu:
        _insert_velocities(values, t_us, chain, init)
    for i, j, rel in skipping:
        factors.add_between(graph, i, j, rel.T_i_j, factors.learned_covariance(rel.cov_rot_trans, cfg, use_imu, rel.rotation_measured, rel.planar),
                            cfg.robust_kernel, cfg.robust_k)
    _add_gnss(graph, t_us, gnss, cfg, gnss_kernel)
    return graph, values


@dataclass
class _Chain:
    """The open-loop start of a batch graph: per state its composed position and velocity guess,
    and whether a relative pose placed it."""

    pos_w: list[np.ndarray]
    vel_guess: list[np.ndarray]
    composed: np.ndarray  # (N,) bool


def _add_chain(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, t_us: np.ndarray,
               rel_by_ij: dict[tuple[int, int], RelativePoseMeasurement],
               skipping: list[tuple[int, int, RelativePoseMeasurement]], imu: Optional[ImuSamples],
               init: InitialState, cfg: GraphConfig, gravity_mps2: float, quiet: bool) -> _Chain:
    """The factors between consecutive states and the poses ``X(j)`` composed along them (an
    interval with neither relative pose nor IMU placed by the relative pose that skips to it)."""
    use_imu = imu is not None
    params = make_preintegration_params(cfg, gravity_mps2) if use_imu else None
    errors = CorrelatedErrors(cfg, use_imu) if cfg.learned_error_correlation > 0 else None
    T_w, vel_w, bias = init.T_w_b, init.vel_w, make_bias(init.bias)
    chain = _Chain([init.T_w_b[:3, 3]], [init.vel_w], np.zeros(t_us.size, dtype=bool))
    T_init = [init.T_w_b]
    reaching: dict[int, tuple[int, RelativePoseMeasurement]] = {}
    for i, j, rel in skipping:
        reaching.setdefault(j, (i, rel))
    bridged: list[tuple[int, int]] = []  # intervals without IMU data
    for j in range(1, t_us.size):
        i = j - 1
        dt_s = (t_us[j] - t_us[i]) / US_PER_S
        rel = rel_by_ij.get((i, j))
        pim = imu_for_interval(imu, int(t_us[i]), int(t_us[j]), bias, params, cfg) if use_imu else None
        if use_imu and pim is None:
            bridged.append((int(t_us[i]), int(t_us[j])))
        if rel is None and pim is None and j not in reaching:
            raise ValueError(f"state {j} at t={int(t_us[j])} us has neither a relative pose nor IMU data")
        add_interval(graph, values, i, j, int(t_us[j]), dt_s, rel, pim, cfg, use_imu, errors)
        T_w, vel_w = predict_next(T_w, vel_w, bias, dt_s, rel, pim, prefer_imu_velocity=False)
        if rel is None and pim is None:  # only a skipping relative pose reaches state j
            m, rel_mj = reaching[j]
            T_w = T_init[m] @ rel_mj.T_i_j
        T_init.append(T_w)
        values.insert(X(j), gtsam.Pose3(T_w))
        chain.pos_w.append(T_w[:3, 3])
        chain.vel_guess.append(vel_w)
        chain.composed[j] = rel is not None
    if not quiet:
        warn_imu_gaps(bridged, t_us.size - 1, cfg)
    return chain


def _insert_velocities(values: gtsam.Values, t_us: np.ndarray, chain: _Chain, init: InitialState) -> None:
    """``V(j)`` and ``B(j)`` of every state after the first: the velocity guesses are central
    differences of the composed positions where both neighbours are composed (second order; LM
    converges in a few iterations from there), the bias the initial one."""
    vel_guess = chain.vel_guess
    if t_us.size > 2:
        central = np.gradient(np.array(chain.pos_w), t_us / US_PER_S, axis=0)
        for j in range(1, t_us.size - 1):
            if chain.composed[j] and chain.composed[j + 1]:
                vel_guess[j] = central[j]
    for j in range(1, t_us.size):
        values.insert(V(j), vel_guess[j])
        values.insert(B(j), make_bias(init.bias))


def _add_gnss(graph: gtsam.NonlinearFactorGraph, t_us: np.ndarray, gnss: Sequence[GnssFix], cfg: GraphConfig,
              gnss_kernel: RobustKernel) -> None:
    """Every fix inside the states' span, attached as ``graph.gnss_attach`` says."""
    for fix in gnss:
        if not t_us[0] <= fix.t_us <= t_us[-1]:
            logger.warning("GNSS fix at t=%d us outside the states [%d, %d] us: skipped",
                           fix.t_us, t_us[0], t_us[-1])
            continue
        i = min(max(int(np.searchsorted(t_us, fix.t_us, side="right")) - 1, 0), t_us.size - 2)
        if t_us.size == 1:
            factors.add_gnss(graph, 0, fix.pos_enu, gnss_sigma(fix, cfg), np.asarray(cfg.gnss_lever_arm_m),
                             gnss_kernel)
        else:
            attach_gnss(graph, fix, i, int(t_us[i]), int(t_us[i + 1]), cfg, gnss_kernel)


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
        t_us = state_stamps(t_us)
        need_cov = self.cfg.compute_covariances or posterior_gate
        cov = marginal_pose_covariances(graph, result, t_us.size) if need_cov else None
        out = result_from_values(t_us, result, imu is not None, cov)
        if posterior_gate:
            # No ISAM2 pass predicted the fixes: gate them against this solution, solve again.
            kept, gate = gate_gnss_posterior(gnss, t_us, out, self.cfg)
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
        t_us = state_stamps(t_us)
        rel_by_ij = match_relative(t_us, rel_poses)
        if any(j != i + 1 for (i, j) in rel_by_ij):
            logger.info("batch_init=incremental: relative poses skip states; starting LM from the "
                        "composed relative poses")
            return composed, None, 0
        cfg = dataclasses.replace(self.cfg, solver=SolverKind.INCREMENTAL,
                                  fixed_lag_s=self.cfg.batch_init_lag_s, compute_covariances=False)
        kept: list[GnssFix] = []
        start = run_incremental(t_us, rel_poses, imu, gnss, init, cfg, self.gravity_mps2, accepted=kept)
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
