"""Consistency of the estimates against ground truth (evaluation only): are the covariances right?

Two views, both reduced by the one definition of NEES and 1σ/2σ coverage,
:func:`hybrid.nees.consistency`:

* the smoothed marginals (:func:`pose_consistency`): the pose error of every state against its
  6x6 marginal, in GTSAM's tangent order ``[rot, trans]`` (body frame);
* each frame's relative pose before any smoothing (:func:`relative_pose_consistency`): the
  network's covariance head (or a baseline's fixed covariance) as the factor graph uses it;
  with the frame errors' autocorrelation (:func:`frame_error_autocorrelation`) and its
  white + Gauss-Markov fit (:func:`fit_correlated_errors`).
"""
from __future__ import annotations

import numpy as np

from graphs.config import GraphConfig
from graphs.factors import scaled_covariance
from graphs.types import SmootherResult
from hybrid.bridge import swap_blocks
from hybrid.engine.sources import RelativePoses
from hybrid.geometry import inverse, se3_log
from hybrid.nees import consistency

UNDEFINED = {"nees": float("nan"), "cov_1sigma": float("nan"), "cov_2sigma": float("nan")}


def pose_errors(result: SmootherResult, gt_body: np.ndarray, skip_first: int = 1
                ) -> tuple[np.ndarray, np.ndarray]:
    """``(E (N, 6), Σ (N, 6, 6))`` of the states with a finite marginal: ``e = Log(T_est^-1
    T_gt)`` in GTSAM's tangent order ``[rot, trans]`` (body frame, matching the marginals). The
    first ``skip_first`` states (fixed by the prior) are skipped."""
    errs, covs = [], []
    for k in range(skip_first, len(result.t_us)):
        cov = result.cov_rot_trans[k]
        if np.all(np.isfinite(cov)):
            errs.append(se3_log(inverse(result.T_w_b[k]) @ gt_body[k]))
            covs.append(cov)
    return np.array(errs, dtype=float).reshape(-1, 6), np.array(covs, dtype=float).reshape(-1, 6, 6)


def pose_consistency(result: SmootherResult, gt_body: np.ndarray, skip_first: int = 1
                     ) -> dict[str, float]:
    """Mean NEES of the marginal pose covariances against ground truth (6, the dimension, when
    they are right) and the 1σ / 2σ coverage of the error components (0.683 / 0.954):
    ``{"nees", "cov_1sigma", "cov_2sigma"}``, NaN without a state to test."""
    return consistency(*pose_errors(result, gt_body, skip_first))


def _frame_errors(rel: RelativePoses, graph_cfg: GraphConfig) -> tuple[np.ndarray, np.ndarray]:
    """Per frame ``e = pose - target`` (N, 6) in the network's ``[x, y, z, roll, pitch, yaw]``
    (angles wrapped to (-π, π]) and the covariance (N, 6, 6) the factor graph uses for it
    (``graph.learned_cov_scale`` and the sigma floors applied), in the same order."""
    target = np.stack([f.target for f in rel.frames])
    err = np.asarray(rel.pose, dtype=float) - target
    err[:, 3:] = (err[:, 3:] + np.pi) % (2 * np.pi) - np.pi
    covs = np.array([swap_blocks(scaled_covariance(swap_blocks(cov), graph_cfg))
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
    if not rel.frames:
        return dict(UNDEFINED)
    err, covs = _frame_errors(rel, graph_cfg)
    usable = []
    for k, (e, used) in enumerate(zip(err, covs)):
        if not (np.all(np.isfinite(used)) and np.all(np.isfinite(e))):  # no target: no error
            continue
        try:
            np.linalg.solve(used, e)
        except np.linalg.LinAlgError:  # a singular covariance tests nothing
            continue
        usable.append(k)
    if not usable:
        return dict(UNDEFINED)
    return consistency(err[usable], covs[usable])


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
