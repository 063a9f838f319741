"""Consistency of covariances with errors, the one definition: NEES ``e^T C^-1 e`` (its mean is
the dimension for right covariances) and coverage, the fraction of error components inside
1 sigma / 2 sigma (0.683 / 0.954 for a Gaussian)."""
from __future__ import annotations

import numpy as np


def nees(errors: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """Normalised estimation error squared ``e_i^T C_i^-1 e_i``.

    Args:
        errors: (N, d) errors.
        covs: (N, d, d) symmetric positive-definite covariances, same component order.

    Returns:
        (N,) NEES values (chi-square with d degrees of freedom if the covariances are right).
    """
    e = np.asarray(errors, dtype=np.float64)
    C = np.asarray(covs, dtype=np.float64)
    if e.ndim != 2 or C.shape != (e.shape[0], e.shape[1], e.shape[1]):
        raise ValueError(f"nees: expected errors (N, d) and covs (N, d, d), got {e.shape} and {C.shape}")
    try:
        x = np.linalg.solve(C, e[..., None])[..., 0]
    except np.linalg.LinAlgError as err:
        raise ValueError("nees: a covariance matrix is singular") from err
    return np.einsum("ni,ni->n", e, x)


def consistency(errors: np.ndarray, covs: np.ndarray) -> dict[str, float]:
    """Mean NEES and 1 sigma / 2 sigma coverage of errors (N, d) against covariances (N, d, d).

    Returns:
        ``{"nees", "cov_1sigma", "cov_2sigma"}``: the mean of :func:`nees` (``d`` when the
        covariances are right) and the fractions of components with ``|e_i| <= 1 / 2 sigma_i``
        (Gaussian: 0.683 / 0.954); NaN for no errors.
    """
    e = np.asarray(errors, dtype=np.float64)
    if e.size == 0:
        return {"nees": float("nan"), "cov_1sigma": float("nan"), "cov_2sigma": float("nan")}
    C = np.asarray(covs, dtype=np.float64)
    z = np.abs(e) / np.sqrt(np.diagonal(C, axis1=1, axis2=2))
    return {"nees": float(np.mean(nees(e, C))), "cov_1sigma": float(np.mean(z <= 1.0)),
            "cov_2sigma": float(np.mean(z <= 2.0))}
