"""Rerun recordings (``--rerun FILE.rrd``): radar, matches, camera, trajectories and uncertainty.

A recording is written to an ``.rrd`` file (no viewer window; open it with ``rerun FILE.rrd``).
Everything is logged against the ``radar_time`` timeline (each frame at the stamp of its second
radar scan, ``t1_us``, as seconds since the epoch) and the ``frame`` sequence timeline:

* ``radar/cartesian``: the cartesian radar image of the frame's second scan (the network's input
  grid, ARCHITECTURE.md), with, in that image's pixel coordinates ``(u, v) = (column, row)``:
  ``radar/cartesian/keypoints`` (the network's keypoints of the first scan) and
  ``radar/cartesian/pseudo_points`` (their matches in the second scan), and
  ``radar/cartesian/inlier_matches``: a line from each keypoint to its match for the matches the
  network's own SVD pose explains, ``|T_k_k1 pseudo - keypoint| <= inlier_radius_m``;
* ``camera/image``: the frame's second camera image (when valid), JPEG-encoded;
* ``world/<trajectory>/position``: each trajectory's position at that stamp [m, world frame], and
  ``world/<trajectory>/path`` (static): the whole trajectory as one line;
* ``world/<trajectory>/covariance``: the ``n_sigma`` position ellipsoid of the marginal covariance
  (world frame), for trajectories that have one.

:func:`write_recording` takes only the plain records of this module. :func:`records_from_run`
builds them from a run's outputs, and :class:`RadarMatchCapture` collects the network's
correspondences while the engine runs (a forward hook, and a wrapper of ``RaciNet.step``).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from hybrid.extras import require_extra

log = logging.getLogger(__name__)

APP_ID = "raci-hybrid"
TIMELINE = "radar_time"
FRAME_TIMELINE = "frame"
# A match counts as an inlier when the SVD pose maps its pseudo-point within this of its keypoint
# (two 0.5 m cartesian pixels of the default grid).
INLIER_RADIUS_M = 1.0
ELLIPSE_N_SIGMA = 2.0
CAMERA_JPEG_QUALITY = 90
_COLOURS = {"ground truth": (20, 20, 20), "open loop": (230, 120, 20), "smoothed": (30, 90, 220),
            "smoothed + GNSS": (40, 170, 60)}


def require_rerun():
    """The ``rerun`` module, or a one-line :class:`ConfigError` saying how to install it."""
    return require_extra("rerun", "--rerun", "viewer", "rerun-sdk")


@dataclass(frozen=True, eq=False)
class RadarFrameRecord:
    """One estimation frame as the viewer shows it.

    t_us: stamp of the frame's second scan [µs]. cart_image ``(P, P)``: cartesian radar image of
    that scan, float in [0, 1] or uint8; cart_res_m: its pixel size [m].
    keypoints_m ``(N, 2)``: keypoints ``[x, y]`` in the first scan's radar frame [m];
    pseudo_m ``(N, 2)``: their matches in the second scan's radar frame [m];
    pose_xy_yaw ``(3,)``: the SVD pose ``[t_x, t_y, yaw]`` of ``T_k_k1`` [m, m, rad] (None: no
    inlier test). camera_rgb ``(H, W, 3)`` uint8 or None.
    """

    t_us: int
    cart_image: np.ndarray
    cart_res_m: float
    keypoints_m: np.ndarray | None = None
    pseudo_m: np.ndarray | None = None
    pose_xy_yaw: np.ndarray | None = None
    camera_rgb: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class TrajectoryRecord:
    """A trajectory: ``t_us (N,)`` [µs], ``positions_m (N, 3)`` in the world frame, and optionally
    ``cov_pos_world (N, 3, 3)`` [m²], the position marginal covariance in the world frame."""

    t_us: np.ndarray
    positions_m: np.ndarray
    cov_pos_world: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.t_us)
        if self.positions_m.shape != (n, 3):
            raise ValueError(f"TrajectoryRecord: positions_m must be ({n}, 3), got "
                             f"{self.positions_m.shape}")
        if self.cov_pos_world is not None and self.cov_pos_world.shape != (n, 3, 3):
            raise ValueError(f"TrajectoryRecord: cov_pos_world must be ({n}, 3, 3), got "
                             f"{self.cov_pos_world.shape}")


def metres_to_pixels(xy_m: np.ndarray, cart_px: int, cart_res_m: float) -> np.ndarray:
    """Radar-frame ``[x, y]`` (N, 2) [m] -> image ``[u, v]`` = ``[column, row]`` [px] of the
    cartesian grid (ARCHITECTURE.md: ``x = (P/2 - 0.5 - row) res``, ``y = (col - P/2 + 0.5) res``)."""
    xy_m = np.asarray(xy_m, float)
    half = cart_px / 2 - 0.5
    return np.stack([xy_m[:, 1] / cart_res_m + half, half - xy_m[:, 0] / cart_res_m], axis=1)


def inlier_mask(keypoints_m: np.ndarray, pseudo_m: np.ndarray, pose_xy_yaw: np.ndarray,
                radius_m: float = INLIER_RADIUS_M) -> np.ndarray:
    """``(N,)`` bool: ``|R(yaw) pseudo + t - keypoint| <= radius_m`` (``T_k_k1`` maps scan k+1
    points into scan k)."""
    tx, ty, yaw = (float(v) for v in pose_xy_yaw)
    c, s = np.cos(yaw), np.sin(yaw)
    moved = pseudo_m @ np.array([[c, s], [-s, c]]) + np.array([tx, ty])
    return np.linalg.norm(moved - keypoints_m, axis=1) <= radius_m


def _ellipsoids(positions: np.ndarray, cov: np.ndarray, n_sigma: float):
    """Half-sizes (N, 3) and rotations (N, 4) ``xyzw`` of the n-sigma ellipsoids."""
    from scipy.spatial.transform import Rotation

    vals, vecs = np.linalg.eigh(0.5 * (cov + np.swapaxes(cov, 1, 2)))
    vecs[np.linalg.det(vecs) < 0, :, 2] *= -1  # proper rotations
    return n_sigma * np.sqrt(np.maximum(vals, 0.0)), Rotation.from_matrix(vecs).as_quat()


def write_recording(path: str | Path, radar_frames: Sequence[RadarFrameRecord],
                    trajectories: Mapping[str, TrajectoryRecord], title: str = "",
                    n_sigma: float = ELLIPSE_N_SIGMA,
                    inlier_radius_m: float = INLIER_RADIUS_M) -> Path:
    """Log the records over time into a new ``.rrd`` file at ``path`` (module docstring)."""
    rr = require_rerun()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APP_ID, recording_id=title or None)
    rec.save(str(path))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # ENU
    for name, tr in trajectories.items():
        key = _entity(name)
        colour = _COLOURS.get(name, (120, 120, 120))
        rec.log(f"world/{key}/path", rr.LineStrips3D([tr.positions_m], colors=[colour]), static=True)
    events: list[tuple[int, str, Any]] = []
    for i, f in enumerate(radar_frames):
        events.append((int(f.t_us), "radar", (i, f)))
    for name, tr in trajectories.items():
        for j, t in enumerate(np.asarray(tr.t_us, np.int64)):
            events.append((int(t), "trajectory", (name, tr, j)))
    frame_of_stamp = {int(f.t_us): i for i, f in enumerate(radar_frames)}
    for t_us, kind, item in sorted(events, key=lambda e: (e[0], e[1])):
        rec.reset_time()  # a state stamp that ends no frame has no frame index
        rec.set_time(TIMELINE, timestamp=t_us * 1e-6)
        if t_us in frame_of_stamp:
            rec.set_time(FRAME_TIMELINE, sequence=frame_of_stamp[t_us])
        if kind == "radar":
            _log_radar(rec, rr, item[1], inlier_radius_m)
        else:
            name, tr, j = item
            key, colour = _entity(name), _COLOURS.get(name, (120, 120, 120))
            rec.log(f"world/{key}/position", rr.Points3D([tr.positions_m[j]], colors=[colour],
                                                         radii=[0.5]))
            if tr.cov_pos_world is not None and np.all(np.isfinite(tr.cov_pos_world[j])):
                half, quat = _ellipsoids(tr.positions_m[j:j + 1], tr.cov_pos_world[j:j + 1], n_sigma)
                rec.log(f"world/{key}/covariance", rr.Ellipsoids3D(
                    centers=tr.positions_m[j:j + 1], half_sizes=half,
                    quaternions=[rr.Quaternion(xyzw=q) for q in quat], colors=[colour]))
    rec.flush()
    rec.disconnect()
    return path


def _entity(name: str) -> str:
    return name.replace(" + ", "_").replace(" ", "_").lower()


def _log_radar(rec, rr, f: RadarFrameRecord, inlier_radius_m: float) -> None:
    img = np.asarray(f.cart_image)
    if img.dtype != np.uint8:
        img = (np.clip(img, 0.0, 1.0) * 255).astype(np.uint8)
    rec.log("radar/cartesian", rr.Image(img))
    P = img.shape[0]
    if f.keypoints_m is not None and f.pseudo_m is not None:
        kp = metres_to_pixels(f.keypoints_m, P, f.cart_res_m)
        ps = metres_to_pixels(f.pseudo_m, P, f.cart_res_m)
        rec.log("radar/cartesian/keypoints", rr.Points2D(kp, colors=[(255, 200, 0)], radii=[1.0]))
        rec.log("radar/cartesian/pseudo_points", rr.Points2D(ps, colors=[(0, 200, 255)], radii=[1.0]))
        ok = (np.ones(len(kp), bool) if f.pose_xy_yaw is None
              else inlier_mask(f.keypoints_m, f.pseudo_m, f.pose_xy_yaw, inlier_radius_m))
        rec.log("radar/cartesian/inlier_matches",
                rr.LineStrips2D(np.stack([kp[ok], ps[ok]], axis=1), colors=[(60, 220, 60)]))
    if f.camera_rgb is not None:
        # JPEG: the camera dominates the file size otherwise (~50 MB per 200 frames at 320x256)
        rec.log("camera/image", rr.Image(np.asarray(f.camera_rgb, np.uint8)).compress(
            jpeg_quality=CAMERA_JPEG_QUALITY))


class RadarMatchCapture:
    """Collects the network's radar correspondences of every call while active (``with``).

    Both entry points of ``RaciNet`` are covered: ``model(...)`` through a forward hook, and
    ``model.step(...)`` (which calls ``forward`` directly) through a wrapper of the instance's
    ``step``. Frames come out in call order: ``keypoints_m``, ``pseudo_m`` ``(F, N, 2)`` and
    ``pose_xy_yaw`` ``(F, 3)``, batch element 0.
    """

    def __init__(self, model) -> None:
        self.model = model
        self._kp: list[np.ndarray] = []
        self._ps: list[np.ndarray] = []
        self._pose: list[np.ndarray] = []

    def _take(self, out) -> None:
        if getattr(out, "radar_keypoints_m", None) is None or out.radar_pose_aux is None:
            return
        self._kp.append(out.radar_keypoints_m[0].detach().float().cpu().numpy())
        self._ps.append(out.radar_pseudo_m[0].detach().float().cpu().numpy())
        self._pose.append(out.radar_pose_aux[0].detach().float().cpu().numpy())

    def __enter__(self) -> "RadarMatchCapture":
        self._handle = self.model.register_forward_hook(lambda _m, _a, out: self._take(out))
        step = self.model.step

        def captured_step(*args, **kwargs):
            out = step(*args, **kwargs)
            self._take(out)
            return out

        self.model.step = captured_step
        return self

    def __exit__(self, *exc) -> None:
        self._handle.remove()
        del self.model.step  # back to the class method

    @property
    def num_frames(self) -> int:
        return sum(len(k) for k in self._kp)

    def matches(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        if not self._kp:
            return None
        return np.concatenate(self._kp), np.concatenate(self._ps), np.concatenate(self._pose)


def records_from_run(seq, frames, data_cfg, trajectories: Mapping[str, Any],
                     capture: RadarMatchCapture | None = None, smoothed_result=None,
                     covariance_of: str = "smoothed"
                     ) -> tuple[list[RadarFrameRecord], dict[str, TrajectoryRecord]]:
    """Viewer records from a run: ``seq`` (``BoreasSequence``), its estimation ``frames``, the
    ``DataConfig`` (cartesian grid), ``{name: Trajectory}``, the match capture, and the smoother's
    result (``cov_rot_trans`` body-frame GTSAM order, ``T_w_b``) whose position marginals become
    the ellipsoids of trajectory ``covariance_of``."""
    from hybrid.data.camera import read_camera_png
    from hybrid.data.radar import polar_to_cartesian

    matches = capture.matches() if capture is not None else None
    if matches is not None and len(matches[0]) != len(frames):
        log.warning("viewer: %d network calls' matches for %d frames; logging the radar without "
                    "matches", len(matches[0]), len(frames))
        matches = None
    radar = []
    for i, f in enumerate(frames):
        scan = seq.load_radar(f.index + 1)
        cart = polar_to_cartesian(scan, data_cfg.radar_cart_px, data_cfg.radar_cart_res_m)
        cam = None
        if f.camera_path1 is not None and f.camera_valid[1]:
            cam = read_camera_png(f.camera_path1, data_cfg.camera_height, data_cfg.camera_width)
        kw = {} if matches is None else dict(keypoints_m=matches[0][i], pseudo_m=matches[1][i],
                                             pose_xy_yaw=matches[2][i])
        radar.append(RadarFrameRecord(t_us=int(f.t1_us), cart_image=cart,
                                      cart_res_m=data_cfg.radar_cart_res_m, camera_rgb=cam, **kw))
    out: dict[str, TrajectoryRecord] = {}
    for name, traj in trajectories.items():
        cov = None
        if name == covariance_of and smoothed_result is not None:
            R = np.asarray(smoothed_result.T_w_b)[:, :3, :3]
            cov_t_b = np.asarray(smoothed_result.cov_rot_trans)[:, 3:, 3:]
            if len(R) == len(traj.t_us):
                cov = R @ cov_t_b @ np.swapaxes(R, 1, 2)
        out[name] = TrajectoryRecord(np.asarray(traj.t_us, np.int64),
                                     np.asarray(traj.positions, float), cov)
    return radar, out
