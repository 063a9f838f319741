"""Relative-pose sources for the factor graph: the network, or perturbed ground truth.

A source turns the estimation frames of a sequence into per-frame relative poses ``[t, r]``
(network order, frame of ``DataConfig.pose_frame``) with a 6x6 covariance in the same order.
The perturbed-ground-truth source has known, correct covariances, so the graph can be tested
honestly (smoothed must beat open-loop; NEES near the dimension).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid.data.frames import EstimationFrame
from hybrid.geometry import pose_to_vec


@dataclass(frozen=True)
class RelativePoses:
    """Per-frame relative poses of a sequence.

    pose ``(N, 6)`` ``[x, y, z, roll, pitch, yaw]`` [m, rad] of ``T_k_k1``; cov ``(N, 6, 6)`` in
    that order; masks ``{name: (N, D)}`` (network only); flags ``(N, 2)`` ``[camera, radar]``
    validity (network only).
    """

    frames: list[EstimationFrame]
    pose: np.ndarray
    cov: np.ndarray
    masks: dict[str, np.ndarray]
    flags: np.ndarray | None = None


def perturbed_ground_truth(frames: list[EstimationFrame], sigmas_t_r: np.ndarray,
                           seed: int = 0) -> RelativePoses:
    """Ground-truth relative poses with Gaussian noise of known per-component sigmas.

    The noise is added in the network's own parametrisation, ``[t, rpy] = [t, rpy]_gt + n`` with
    ``n ~ N(0, diag(sigmas^2))``, and the reported covariance is exactly ``diag(sigmas^2)``:
    the same error model the network's Gaussian NLL assumes, so the bridge and the graph see
    a perfectly calibrated source.
    """
    sig = np.asarray(sigmas_t_r, dtype=float)
    if sig.shape != (6,) or np.any(sig <= 0):
        raise ValueError(f"perturbed_ground_truth: expected 6 positive sigmas [t(3) m, r(3) rad], "
                         f"got {sig}")
    rng = np.random.default_rng(seed)
    pose = np.stack([pose_to_vec(f.T_rel_gt) for f in frames])
    pose = pose + rng.normal(0.0, 1.0, pose.shape) * sig
    cov = np.broadcast_to(np.diag(sig**2), (len(frames), 6, 6)).copy()
    return RelativePoses(frames=frames, pose=pose, cov=cov, masks={})
