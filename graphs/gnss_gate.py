"""Innovation gate of GNSS fixes: reject a fix the state estimate says cannot be right.

A GNSS receiver in a city reports multipath or a wrong ambiguity fix as a confident position
tens of metres off. A Gaussian GNSS factor lets one such fix drag the whole trajectory; so each
fix is tested before it enters the graph. With the predicted antenna position ``p`` and its
covariance ``P`` (from the state's marginal, the lever arm included) and the fix ``z`` with its
covariance ``R``, the innovation ``r = z - p`` has covariance ``S = P + R``; the squared
Mahalanobis distance ``d2 = r^T S^-1 r`` is chi-square with 3 degrees of freedom for a good fix.
Fixes with ``d2 > graph.gnss_gate_chi2`` are rejected.

A gate trusts the predicted covariance. If the odometry drifts further than its covariance says
(an over-confident front end, a long outage), every fix would be rejected from then on, so the
gate re-acquires the estimate, but only on evidence of drift: ``graph.gnss_gate_max_consecutive``
rejected fixes in a row that agree with each other *and* with the motion the odometry predicts
(each innovation equals the previous one within the two fixes' noise,
``(r - r_prev)^T (R + R_prev)^-1 (r - r_prev) <= threshold``: a drifted estimate is off by the
same offset at every fix, while outliers scatter), with an offset the odometry could have drifted
(``d2`` with the predicted covariance inflated :data:`DRIFT_INFLATION` times, i.e. within 5 of
its sigmas). A number of rejections alone never re-acquires: a burst of outliers, however long,
stays out, and so does a receiver that jumps far or walks away along the drive.

Used by :class:`graphs.incremental.IncrementalSmoother` (the streaming estimator and the ISAM2
pass that starts a batch solve) and by the batch smoother's posterior gate.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from graphs.types import GnssFix

logger = logging.getLogger(__name__)

# A drifted estimate is re-acquired while its offset is within sqrt(DRIFT_INFLATION) = 5 of the
# predicted sigmas: a calibrated front end is not over-confident by more, while a multipath
# burst tens of metres off, or a receiver walking away along the drive, is farther.
DRIFT_INFLATION = 25.0


def skew(v: np.ndarray) -> np.ndarray:
    """(3, 3) cross-product matrix ``[v]x``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def antenna_prediction(T_w_b: np.ndarray, cov_rot_trans: np.ndarray,
                       lever_arm_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Antenna position ``t + R arm`` (3,) [m] in the world frame and its (3, 3) covariance.

    ``cov_rot_trans`` is the pose marginal in GTSAM's body-frame tangent ``[omega, v]``; the
    antenna's Jacobian is ``[-R [arm]x, R]``.
    """
    R = T_w_b[:3, :3]
    arm = np.asarray(lever_arm_b, dtype=float)
    H = np.hstack([-R @ skew(arm), R])
    return T_w_b[:3, 3] + R @ arm, H @ np.asarray(cov_rot_trans, dtype=float) @ H.T


def innovation_d2(pos_pred: np.ndarray, cov_pred: np.ndarray, pos_fix: np.ndarray,
                  sigma_fix_m: np.ndarray) -> float:
    """Squared Mahalanobis distance of the fix from the prediction, ``r^T (P + R)^-1 r``.

    A non-finite or singular innovation covariance returns inf (the fix cannot be tested and is
    treated as an outlier; the consecutive-rejection rule keeps that from lasting).
    """
    r = np.asarray(pos_fix, dtype=float) - np.asarray(pos_pred, dtype=float)
    S = np.asarray(cov_pred, dtype=float) + np.diag(np.asarray(sigma_fix_m, dtype=float) ** 2)
    if not (np.all(np.isfinite(S)) and np.all(np.isfinite(r))):
        return float("inf")
    try:
        return float(r @ np.linalg.solve(S, r))
    except np.linalg.LinAlgError:
        return float("inf")


@dataclass
class GnssGate:
    """Chi-square gate with counters (one per smoother).

    ``threshold``: reject ``d2 > threshold`` (0 disables the gate); ``max_consecutive``: the
    number of agreeing rejected fixes in a row that re-acquire a drifted estimate (module
    docstring; 0: never). ``rejected`` holds ``(t_us, d2)`` per rejection.
    """

    threshold: float
    max_consecutive: int
    checked: int = 0
    rejected: list[tuple[int, float]] = field(default_factory=list)
    reacquired: int = 0
    _run: int = 0  # agreeing rejected fixes in a row, the current one included
    _last_rejected: Optional[tuple[np.ndarray, np.ndarray]] = None  # (innovation, fix sigma)

    @property
    def enabled(self) -> bool:
        return self.threshold > 0.0

    @property
    def n_rejected(self) -> int:
        return len(self.rejected)

    def _agrees_with_previous(self, innovation: np.ndarray, sigma: np.ndarray) -> bool:
        if self._last_rejected is None:
            return False
        r_prev, sigma_prev = self._last_rejected
        return innovation_d2(r_prev, np.zeros((3, 3)), innovation,
                             np.sqrt(sigma**2 + sigma_prev**2)) <= self.threshold

    def test(self, fix: GnssFix, pos_pred: np.ndarray, cov_pred: np.ndarray,
             sigma_fix_m: Optional[np.ndarray] = None) -> bool:
        """True when ``fix`` may enter the graph; counts and remembers rejections."""
        if not self.enabled:
            return True
        self.checked += 1
        sigma = np.asarray(fix.sigma_m if sigma_fix_m is None else sigma_fix_m, dtype=float)
        d2 = innovation_d2(pos_pred, cov_pred, fix.pos_enu, sigma)
        if d2 <= self.threshold:
            self._run, self._last_rejected = 0, None
            return True
        innovation = np.asarray(fix.pos_enu, dtype=float) - np.asarray(pos_pred, dtype=float)
        self._run = self._run + 1 if self._agrees_with_previous(innovation, sigma) else 1
        plausible = innovation_d2(pos_pred, DRIFT_INFLATION * np.asarray(cov_pred, dtype=float),
                                  fix.pos_enu, sigma) <= self.threshold
        if self.max_consecutive >= 2 and self._run >= self.max_consecutive and plausible:
            logger.debug("GNSS fix at t=%d us (d2 %.3g) accepted: %d fixes in a row agree on the "
                         "estimate's drift", fix.t_us, d2, self._run)
            self._run, self._last_rejected = 0, None
            self.reacquired += 1
            return True
        self._last_rejected = (innovation, sigma)
        self.rejected.append((int(fix.t_us), d2))
        logger.debug("GNSS fix at t=%d us rejected: innovation d2 %.3g > %.3g", fix.t_us, d2,
                     self.threshold)
        return False

    def summary(self) -> str:
        """One line: how many fixes were tested, rejected and accepted after a rejection run."""
        worst = max((d for _, d in self.rejected), default=float("nan"))
        return (f"GNSS innovation gate: {self.n_rejected} of {self.checked} fixes rejected "
                f"(chi-square d2 > {self.threshold:.3g}, largest {worst:.3g}); "
                f"{self.reacquired} accepted beyond the gate, where fixes in a row agreed on a drift")

    def log_summary(self) -> None:
        """Log :meth:`summary` once: a warning when fixes were rejected, else at debug level."""
        if self.n_rejected or self.reacquired:
            logger.warning("%s", self.summary())
        elif self.checked:
            logger.debug("%s", self.summary())
