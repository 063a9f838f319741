"""The incremental smoother: ISAM2 (or its fixed-lag variant, ``graph.fixed_lag_s > 0``), one
state at a time, each GNSS fix tested against the state predicted without it."""
from __future__ import annotations

import dataclasses
import math
from typing import Optional, Sequence

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, E, V, X

from graphs.config import GraphConfig
from graphs.correlated_errors import CorrelatedErrors
from graphs.gnss_attach import attach_gnss, gnss_prediction, gnss_sigma
from graphs.gnss_gate import GnssGate
from graphs.imu import US_PER_S, make_bias, make_preintegration_params
from graphs.initial_state import InitialState
from graphs.intervals import (STAMP_TOL_US, add_first_state, add_interval, imu_for_interval, match_relative,
                              predict_next, state_stamps, warn_imu_gaps)
from graphs.types import GnssFix, ImuSamples, RelativePoseMeasurement, SmootherResult, StateEstimate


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
        add_first_state(graph, values, init, cfg, self.use_imu)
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
        pim = imu_for_interval(imu, t_i, t_us, bias_i, self._params, self.cfg) if self.use_imu else None
        if rel_pose is None and pim is None:
            raise ValueError(f"add_state: state at t={t_us} us has neither a relative pose nor IMU data")
        if self.use_imu and pim is None:
            self.imu_bridged.append((t_i, t_us))
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        # Fixed lag: an error state older than the window is marginalised; start a new chain.
        max_link_s = self.cfg.fixed_lag_s - 1e-6 if self._lag else math.inf
        add_interval(graph, values, i, j, t_us, dt_s, rel_pose, pim, self.cfg, self.use_imu, self._errors,
                      max_link_s)
        T_w_j, vel_w_j = predict_next(self._T[i], self._vel[i], bias_i, dt_s, rel_pose, pim,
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
                    if self.gnss_gate.test(f, *gnss_prediction(f, self._T[i], self._T[j], t_i, t_us, P_j,
                                                                self.cfg), gnss_sigma(f, self.cfg))]
            graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        else:
            kept = list(gnss_fixes)
        for fix in kept:
            if attach_gnss(graph, fix, i, t_i, t_us, self.cfg):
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


def run_incremental(t_us: np.ndarray, rel_poses: Sequence[RelativePoseMeasurement], imu: Optional[ImuSamples],
                    gnss: Sequence[GnssFix], init: InitialState, cfg: GraphConfig,
                    gravity_mps2: float, accepted: Optional[list[GnssFix]] = None) -> SmootherResult:
    """A whole sequence through :class:`IncrementalSmoother`, the states in order; its relative
    poses must join consecutive states (a missing one means IMU-only propagation for that
    interval). ``accepted`` (a list) receives the GNSS fixes the gate let into the graph."""
    t_us = state_stamps(t_us)
    rel_by_ij = match_relative(t_us, rel_poses)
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
        warn_imu_gaps(smoother.imu_bridged, t_us.size - 1, cfg)
    smoother.gnss_gate.log_summary()
    return dataclasses.replace(smoother.result(), gnss_rejected=smoother.gnss_gate.n_rejected)
