"""Optical flow of simulated camera images, for evaluation (tests, benchmarks): the true flow a
static scene's depth and the camera motion imply, and how well Lucas-Kanade tracks it."""
from __future__ import annotations

import cv2
import numpy as np

from hybrid.geometry import inverse


def motion_flow(depth: np.ndarray, K: np.ndarray, T_c0_c1: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Optical flow implied by a static scene's depth and the camera motion.

    Args:
        depth: (H, W) depth of frame 0 along the optical axis [m] (``inf`` = sky).
        K: (3, 3) intrinsics [px]. T_c0_c1: (4, 4) pose of camera 1 in camera 0.
    Returns:
        ``flow (H, W, 2)`` float32 [px] (pixel of frame 0 -> its position in frame 1) and
        ``valid (H, W)`` bool (finite depth, in front of camera 1).
    """
    depth = np.asarray(depth, np.float64)
    H, W = depth.shape
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T
    finite = np.isfinite(depth)
    X0 = rays * np.where(finite, depth, 1.0)[..., None]
    T_c1_c0 = inverse(T_c0_c1)
    X1 = X0 @ T_c1_c0[:3, :3].T + T_c1_c0[:3, 3]
    valid = finite & (X1[..., 2] > 0.3)
    p = X1 @ np.asarray(K, float).T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv1 = p[..., :2] / p[..., 2:3]
    flow = np.where(valid[..., None], uv1 - np.stack([u, v], -1), 0.0)
    return flow.astype(np.float32), valid


def tracked_flow_error(rgb0: np.ndarray, rgb1: np.ndarray, flow_true: np.ndarray,
                       valid: np.ndarray, max_corners: int = 400, border_px: int = 8) -> float:
    """Median end-point error [px] of pyramidal Lucas-Kanade tracks against the true flow.

    Shi-Tomasi corners of frame 0 (inside ``valid``, away from the border) are tracked into frame
    1; a track that LK reports lost counts as an infinite error, so losing features degrades the
    score as much as tracking them wrongly. Returns ``inf`` when no corner is found.
    """
    g0 = cv2.cvtColor(rgb0, cv2.COLOR_RGB2GRAY)
    g1 = cv2.cvtColor(rgb1, cv2.COLOR_RGB2GRAY)
    mask = valid.copy()
    mask[:border_px], mask[-border_px:], mask[:, :border_px], mask[:, -border_px:] = (False,) * 4
    pts = cv2.goodFeaturesToTrack(g0, max_corners, 0.01, 5, mask=mask.astype(np.uint8))
    if pts is None:
        return float("inf")
    p1, status, _ = cv2.calcOpticalFlowPyrLK(g0, g1, pts, None, winSize=(21, 21), maxLevel=4)
    p0 = pts[:, 0]
    ij = np.clip(np.round(p0).astype(int), 0, [g0.shape[1] - 1, g0.shape[0] - 1])
    err = np.linalg.norm((p1[:, 0] - p0) - flow_true[ij[:, 1], ij[:, 0]], axis=1)
    err = np.where(status[:, 0] == 1, err, np.inf)
    return float(np.median(err))
