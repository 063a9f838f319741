"""PNG plots of a run (matplotlib, Agg backend; written atomically)."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hybrid.trajectory import Trajectory  # noqa: E402


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


# One look per trajectory name in every top-down figure.
TRAJECTORY_STYLES = {"ground truth": dict(color="k", lw=2.0), "open loop": dict(color="tab:red", lw=1.2),
                     "smoothed": dict(color="tab:blue", lw=1.2),
                     "smoothed + GNSS": dict(color="tab:green", lw=1.2)}


def _finish_top_down(fig, ax, path: Path, xlabel: str, ylabel: str, title: str) -> Path:
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    return _save(fig, path)


def plot_trajectories(path: Path, trajectories: Mapping[str, Trajectory],
                      gnss_xy: np.ndarray | None = None, title: str = "") -> Path:
    """Top-down (east/north) view of the trajectories, relative to the first ground-truth pose."""
    fig, ax = plt.subplots(figsize=(7, 7))
    origin = next(iter(trajectories.values())).positions[0, :2]
    for name, traj in trajectories.items():
        xy = traj.positions[:, :2] - origin
        ax.plot(xy[:, 0], xy[:, 1], label=name, **TRAJECTORY_STYLES.get(name, {}))
    if gnss_xy is not None and len(gnss_xy):
        g = gnss_xy - origin
        ax.scatter(g[:, 0], g[:, 1], s=6, c="tab:green", alpha=0.4, label="GNSS fixes")
    return _finish_top_down(fig, ax, path, "east [m]", "north [m]", title or "trajectories (top-down)")


def plot_radar_frame_trajectories(path: Path, trajectories: Mapping[str, Trajectory],
                                  title: str = "") -> Path:
    """Top-down view of radar-frame trajectories (world = the first scan's radar frame: x
    forward, y right, z down): ahead drawn up and right drawn right, as seen from above; the
    smoothed line dashed (without an IMU it lies on the open loop)."""
    fig, ax = plt.subplots(figsize=(7, 7))
    for name, traj in trajectories.items():
        xy = traj.positions[:, :2]
        style = dict(TRAJECTORY_STYLES.get(name, {}), **({"ls": "--"} if name == "smoothed" else {}))
        ax.plot(xy[:, 1], xy[:, 0], marker=".", ms=4, label=name, **style)
    return _finish_top_down(fig, ax, path, "right of the first scan [m]", "ahead of the first scan [m]",
                            title or "trajectories (top-down, radar frame)")


def plot_segment_errors(path: Path, metrics: Mapping[str, Mapping]) -> Path:
    """Translation and rotation error vs KITTI segment length per trajectory."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    for name, m in metrics.items():
        rows = m.get("per_length") or []
        if not rows:
            continue
        L = [r["length_m"] for r in rows]
        a1.plot(L, [r["t_err_pct"] for r in rows], "o-", label=name)
        a2.plot(L, [r["r_err_deg_per_100m"] for r in rows], "o-", label=name)
    a1.set_xlabel("segment length [m]")
    a1.set_ylabel("translation error [%]")
    a2.set_xlabel("segment length [m]")
    a2.set_ylabel("rotation error [deg/100 m]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        if a.lines:
            a.legend()
        else:  # sequence shorter than the shortest (100 m) segment
            a.text(0.5, 0.5, "no segment >= 100 m", ha="center", transform=a.transAxes)
    return _save(fig, path)


def plot_masks(path: Path, masks: Mapping[str, np.ndarray], t_s: np.ndarray,
               flags: np.ndarray | None = None, no_masks: str = "the front end has none") -> Path:
    """Attention masks over the sequence: one heat map (feature x time) per mask, plus the
    per-frame mean (like the paper's mask figure); without masks, the camera flags and the
    ``no_masks`` note."""
    names = list(masks)
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(10, 2.0 * (len(names) + 1)),
                             sharex=True, squeeze=False)
    axes = axes[:, 0]
    extent = [float(t_s[0]), float(t_s[-1]) if len(t_s) > 1 else float(t_s[0]) + 1, 0, 1]
    for ax, name in zip(axes, names):
        m = masks[name]
        ax.imshow(m.T, aspect="auto", origin="lower", cmap="viridis", vmin=0, vmax=1,
                  extent=[extent[0], extent[1], 0, m.shape[1]])
        ax.set_ylabel(f"{name}\nfeature")
    ax = axes[-1]
    for name in names:
        ax.plot(t_s, masks[name].mean(axis=1), label=name)
    if flags is not None:
        cam_bad = flags[:, 0] < 0.5
        if cam_bad.any():
            ax.fill_between(t_s, 0, 1, where=cam_bad, color="red", alpha=0.15,
                            label="camera missing")
    if not names:  # a front end without masks (a scan matcher): the figure says so
        ax.text(0.5, 0.5, f"no attention masks: {no_masks}", ha="center", va="center",
                transform=ax.transAxes)
    ax.set_ylim(0, 1)
    ax.set_ylabel("mean mask")
    ax.set_xlabel("time [s]")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, ncol=3)
    return _save(fig, path)


def plot_covariance_ellipses(path: Path, gt: Trajectory, est: Trajectory, cov_rot_trans: np.ndarray,
                             R_w_b: np.ndarray, every: int = 10, n_sigma: float = 2.0) -> Path:
    """Horizontal position uncertainty (n-sigma ellipses of the marginals) along the trajectory."""
    fig, ax = plt.subplots(figsize=(7, 7))
    origin = gt.positions[0, :2]
    ax.plot(*(gt.positions[:, :2] - origin).T, "k-", lw=1.5, label="ground truth")
    ax.plot(*(est.positions[:, :2] - origin).T, "b-", lw=1.0, label="smoothed")
    theta = np.linspace(0, 2 * np.pi, 48)
    circle = np.stack([np.cos(theta), np.sin(theta)])
    for k in range(0, len(est.t_us), every):
        cov_t_b = cov_rot_trans[k, 3:, 3:]
        if not np.all(np.isfinite(cov_t_b)):
            continue
        cov_w = (R_w_b[k] @ cov_t_b @ R_w_b[k].T)[:2, :2]
        vals, vecs = np.linalg.eigh(0.5 * (cov_w + cov_w.T))
        pts = vecs @ (np.sqrt(np.maximum(vals, 0))[:, None] * circle) * n_sigma
        c = est.positions[k, :2] - origin
        ax.plot(c[0] + pts[0], c[1] + pts[1], "tab:orange", lw=0.8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"{n_sigma:g}-sigma horizontal position ellipses (every {every} states)")
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)
