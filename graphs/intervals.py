"""What the graph holds at and between states, shared by the batch and the incremental smoother:
the first state's priors, the factors between consecutive states (the learned relative pose and
the IMU factor, or the IMU's random-walk bridge where samples are missing), the initial guess
of the next state, and the matching of relative poses to their states."""
from __future__ import annotations

import logging
import math
from typing import Optional, Sequence

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, V, X

from graphs import factors
from graphs.config import GraphConfig
from graphs.correlated_errors import CorrelatedErrors
from graphs.imu import US_PER_S, make_bias, preintegrate
from graphs.initial_state import InitialState
from graphs.types import ImuSamples, RelativePoseMeasurement, check_increasing, check_shape

logger = logging.getLogger(__name__)

STAMP_TOL_US = 1000  # a relative pose's stamps must match its states' stamps this closely [us]


def add_first_state(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, init: InitialState,
                    cfg: GraphConfig, use_imu: bool) -> None:
    """State 0 with its priors: pose, and with the IMU velocity and bias."""
    factors.add_pose_prior(graph, 0, init.T_w_b, factors.pose_prior_sigmas(cfg, use_imu))
    values.insert(X(0), gtsam.Pose3(init.T_w_b))
    if use_imu:
        vel_sigma = cfg.prior_vel_sigma_mps if init.vel_sigma_mps is None else init.vel_sigma_mps
        factors.add_velocity_prior(graph, 0, init.vel_w, vel_sigma)
        factors.add_bias_prior(graph, 0, init.bias, factors.bias_prior_sigmas(cfg))
        values.insert(V(0), init.vel_w)
        values.insert(B(0), make_bias(init.bias))


def imu_for_interval(imu: Optional[ImuSamples], t0_us: int, t1_us: int, bias: gtsam.imuBias.ConstantBias,
                      params: gtsam.PreintegrationCombinedParams,
                      cfg: GraphConfig) -> Optional[gtsam.PreintegratedCombinedMeasurements]:
    """Preintegrated IMU over [t0, t1], or None where the samples do not cover it (logged at
    debug level; the callers count such intervals and warn once, :func:`warn_imu_gaps`)."""
    if imu is None:
        return None
    try:
        return preintegrate(imu.slice_us(t0_us, t1_us), t0_us, t1_us, bias, params,
                            max_gap_us=int(cfg.imu_max_gap_s * US_PER_S))
    except ValueError as err:
        logger.debug("no IMU factor for [%d, %d] us (%s): bridged", t0_us, t1_us, err)
        return None


def warn_imu_gaps(bridged: list[tuple[int, int]], n_intervals: int, cfg: GraphConfig) -> None:
    """One warning for all the intervals without IMU data, with their count and extent."""
    if not bridged:
        return
    runs = 1 + sum(1 for (_, b), (c, _) in zip(bridged, bridged[1:]) if c != b)
    logger.warning("IMU: %d of %d state intervals (%d gap(s), first [%d, %d] us) have no IMU data "
                   "(gaps > %.3f s): velocity and bias bridged by random walks", len(bridged),
                   n_intervals, runs, bridged[0][0], bridged[0][1], cfg.imu_max_gap_s)


def add_interval(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, i: int, j: int, t_j_us: int,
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


def predict_next(T_w_i: np.ndarray, vel_w_i: np.ndarray, bias_i: gtsam.imuBias.ConstantBias,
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


def state_stamps(t_us: np.ndarray) -> np.ndarray:
    """The state stamps as int64, checked: at least one, strictly increasing."""
    t = np.asarray(t_us)
    check_shape("state t_us", t, (-1,))
    if t.size < 1:
        raise ValueError("state t_us: expected at least 1 state stamp, got 0")
    t = t.astype(np.int64)
    check_increasing("state t_us", t)
    return t


def match_relative(t_us: np.ndarray, rel_poses: Sequence[RelativePoseMeasurement]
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
