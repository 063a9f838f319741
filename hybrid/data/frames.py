"""Estimation frames: the interval between two consecutive radar scans (DESIGN §2).

Frame ``k`` of a sequence spans radar scans ``k`` and ``k + 1`` (stamps ``t0_us``, ``t1_us`` from
the radar file names). For each frame:

* **Camera**: for each radar stamp the camera image closest in time, valid when it lies within
  ``cfg.max_camera_offset_s`` of the stamp (:func:`camera_for_stamp`). The flag belongs to the
  radar stamp, not to the frame, so the two frames that share a stamp see the same image with
  the same flag (the streaming estimator and the windowed network use this same rule).
* **IMU**: ``imu_resampled`` = ``cfg.imu_samples`` samples uniformly over ``[t0, t1]`` (linear
  interpolation) and ``imu_raw`` = the raw samples inside with interpolated end samples exactly
  at ``t0`` and ``t1`` (for preintegration), both in the Applanix/body frame.
* **Ground truth** (labels only; optional): ``applanix/radar_poses.csv`` at the two radar stamps — the rows themselves
  when the pose stamps equal the scan stamps (the usual Boreas case), otherwise interpolated
  (linear translation, geodesic rotation). ``T_rel_gt = inv(T_enu_k) @ T_enu_k1`` in the radar
  frame, or in the Applanix frame with ``cfg.pose_frame = applanix``
  (``T_b_k_b_k1 = T_applanix_radar @ T_rel_radar @ inv(T_applanix_radar)``); ``target`` is its
  network 6-vector ``[x, y, z, roll, pitch, yaw]``. Without the pose file, or outside its span,
  both are NaN (``has_target`` False): the frame is kept for estimation, training skips it.

Gaps (documented behaviour; each kind raises one :class:`GapWarning` per sequence and is logged):

* radar scans more than ``cfg.max_gap_radar_s`` apart: the frame spanning them is dropped;
* a frame outside the IMU span: dropped;
* an IMU gap longer than ``cfg.max_gap_imu_s`` overlapping a frame: the frame is kept with
  ``imu_gap`` set (``imu_resampled`` is interpolated across the gap, ``imu_raw`` has the gap) so
  that the network still gives a relative pose there and the factor graph bridges the missing
  preintegration (the engine gives a front end whose rotation is the gyro's the radar's own yaw
  there instead, :mod:`hybrid.engine.radar_yaw`); training windows skip such frames
  (``FrameWindowDataset``);
* a frame outside the ground-truth pose span: kept, without a target;
* a camera gap (consecutive images more than ``cfg.max_gap_camera_s`` apart) overlapping the
  frame: kept with ``camera_gap`` set (logged); the stamps inside it have no image within the
  offset and are camera-invalid by the per-stamp rule.

``follows_gap`` is True on the first frame of each run of consecutive frames (the previous
frame was dropped or does not exist), so windows and the factor graph know where chains break.
"""
from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hybrid.constants import US_PER_S
from hybrid.data.config import DataConfig, PoseFrame
from hybrid.data.imu import ImuData, resample_imu, slice_imu
from hybrid.data.sequence import BoreasSequence
from hybrid.geometry import inverse, pose_to_vec, relative

log = logging.getLogger(__name__)


class GapWarning(UserWarning):
    """A sensor stream of a sequence has gaps longer than the configured bound."""


@dataclass(frozen=True, eq=False)
class EstimationFrame:
    """One estimation frame (radar scan ``index`` -> ``index + 1``); torch-free.

    Attributes:
        sequence: name of the sequence folder.
        index: radar scan index ``k`` of the frame's start.
        t0_us, t1_us: radar stamps of scans k and k+1 [µs].
        radar_path0, radar_path1: the two radar PNGs.
        camera_path0, camera_path1: closest camera PNG to each radar stamp (None if none within
            ``max_camera_offset_s``).
        camera_valid: (valid at t0, valid at t1).
        imu_resampled: (n, 6) ``[acc_b, omega_b]`` uniformly over [t0, t1], body frame.
        imu_raw: raw body-frame samples over exactly [t0, t1].
        T_rel_gt: (4, 4) ground-truth ``T_k_k1`` in the ``pose_frame`` (NaN without ground truth).
        target: (6,) ``[x, y, z, roll, pitch, yaw]`` of ``T_rel_gt`` [m, rad] (NaN likewise).
        camera_gap: a camera gap overlaps the frame.
        imu_gap: an IMU gap overlaps the frame (kept for inference, skipped in training).
        follows_gap: first frame of a run of consecutive frames.
    """

    sequence: str
    index: int
    t0_us: int
    t1_us: int
    radar_path0: Path
    radar_path1: Path
    camera_path0: Path | None
    camera_path1: Path | None
    camera_valid: tuple[bool, bool]
    imu_resampled: np.ndarray
    imu_raw: ImuData
    T_rel_gt: np.ndarray
    target: np.ndarray
    camera_gap: bool = False
    imu_gap: bool = False
    follows_gap: bool = False

    @property
    def dt_s(self) -> float:
        return (self.t1_us - self.t0_us) / US_PER_S

    @property
    def has_target(self) -> bool:
        """Ground truth covers both stamps (the frame can be a training label)."""
        return bool(np.all(np.isfinite(self.target)))


def _gap_intervals(t_us: np.ndarray, max_gap_s: float) -> np.ndarray:
    """(G, 2) int64 ``[start, end]`` of the steps of ``t_us`` longer than ``max_gap_s``."""
    if len(t_us) < 2:
        return np.zeros((0, 2), np.int64)
    steps = np.diff(t_us)
    idx = np.nonzero(steps > max_gap_s * US_PER_S)[0]
    return np.stack([t_us[idx], t_us[idx + 1]], axis=1).astype(np.int64)


def find_gaps(t_us: np.ndarray, max_gap_s: float) -> list[tuple[int, float]]:
    """Gaps of a stamp stream: list of ``(start t_us, length [s])`` longer than ``max_gap_s``."""
    return [(int(a), (int(b) - int(a)) / US_PER_S) for a, b in _gap_intervals(t_us, max_gap_s)]


def _overlaps(intervals: np.ndarray, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
    """(F,) bool: frame ``[t0, t1]`` overlaps one of the open ``intervals`` (G, 2)."""
    if len(intervals) == 0:
        return np.zeros(len(t0), bool)
    starts, ends = intervals[:, 0], intervals[:, 1]  # sorted, non-overlapping
    # The last interval starting before t1 is the only candidate that can reach past t0.
    j = np.searchsorted(starts, t1, side="left") - 1
    return (j >= 0) & (ends[np.maximum(j, 0)] > t0)


def _warn(seq: BoreasSequence, what: str, gaps: np.ndarray, dropped: int, effect: str) -> None:
    first = gaps[0]
    msg = (f"{seq.name}: {len(gaps)} {what} gap(s) (first at {int(first[0])} µs, "
           f"{(first[1] - first[0]) / US_PER_S:.3f} s); {dropped} frame(s) {effect}")
    log.warning(msg)
    warnings.warn(msg, GapWarning, stacklevel=3)


def _gt_poses(seq: BoreasSequence, cfg: DataConfig, t_us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``T_enu_<pose_frame>`` (N, 4, 4) at the radar stamps and (N,) bool "covered by GT"
    (NaN / False everywhere without ``applanix/radar_poses.csv``)."""
    if not seq.has_poses("radar"):
        return np.full((len(t_us), 4, 4), np.nan), np.zeros(len(t_us), bool)
    table = seq.poses("radar")
    covered = (t_us >= table.t_us[0]) & (t_us <= table.t_us[-1])
    T = np.full((len(t_us), 4, 4), np.nan)
    pos = np.searchsorted(table.t_us, t_us)
    exact = covered & (table.t_us[np.minimum(pos, len(table) - 1)] == t_us)
    T[exact] = table.T_enu_sensor[pos[exact]]
    interp = covered & ~exact
    if np.any(interp):
        T[interp] = table.interpolate(t_us[interp])
    if cfg.pose_frame is PoseFrame.APPLANIX:
        T = T @ inverse(seq.calib.T_applanix_radar)  # T_enu_b = T_enu_radar @ T_radar_applanix
    return T, covered


def _nearest(stamps: np.ndarray, t_us: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the stamp nearest each query (the earlier one on a tie) and its |offset| [µs]
    (inf without stamps)."""
    stamps, t_us = np.asarray(stamps, np.int64), np.asarray(t_us, np.int64)
    if len(stamps) == 0:
        return np.zeros(len(t_us), np.int64), np.full(len(t_us), np.inf)
    hi = np.clip(np.searchsorted(stamps, t_us), 0, len(stamps) - 1)
    lo = np.clip(hi - 1, 0, len(stamps) - 1)
    pick = np.where(np.abs(stamps[lo] - t_us) <= np.abs(stamps[hi] - t_us), lo, hi)
    return pick, np.abs(stamps[pick] - t_us).astype(np.float64)


def spans_radar_gap(t0_us, t1_us, max_gap_radar_s: float):
    """Whether the frame between radar stamps ``t0_us`` and ``t1_us`` spans a radar gap: the two
    scans lie more than ``max_gap_radar_s`` apart. Such a frame gets no network relative pose:
    the reader drops it (:func:`build_frames`, training labels) and the streaming engine
    propagates its interval with the IMU only. Scalars (a bool) or arrays (elementwise)."""
    return (np.asarray(t1_us) - np.asarray(t0_us)) > max_gap_radar_s * US_PER_S


def camera_for_stamp(camera_us: np.ndarray, t_us: int, max_offset_s: float) -> int | None:
    """Index into ``camera_us`` of the image of radar stamp ``t_us``: the closest one (the
    earlier on a tie), or None when none lies within ``max_offset_s``. The one camera rule of
    the offline reader and the streaming estimator (which calls it once an image at or after
    ``t_us`` has arrived, or once the IMU is past ``t_us + max_offset_s``)."""
    idx, off_us = _nearest(camera_us, np.array([t_us], np.int64))
    return int(idx[0]) if off_us[0] <= max_offset_s * US_PER_S else None


def build_frames(seq: BoreasSequence, cfg: DataConfig | None = None) -> list[EstimationFrame]:
    """All estimation frames of ``seq`` (gap handling in the module docstring).

    Raises:
        DataError: missing/malformed IMU or calibration, malformed radar poses (names the file).
    """
    cfg = cfg if cfg is not None else seq.cfg
    r_us = seq.radar_stamps_us
    if len(r_us) < 2:
        log.warning("%s: %d radar scan(s): no estimation frame", seq.name, len(r_us))
        return []
    t0, t1 = r_us[:-1], r_us[1:]
    keep = np.ones(len(t0), bool)

    # Radar gaps: drop the frames that span them.
    radar_gaps = _gap_intervals(r_us, cfg.max_gap_radar_s)
    radar_bad = spans_radar_gap(t0, t1, cfg.max_gap_radar_s)
    if len(radar_gaps):
        _warn(seq, "radar", radar_gaps, int(radar_bad.sum()), "spanning them dropped")
    keep &= ~radar_bad

    # IMU: coverage and gaps.
    imu = seq.imu_body()
    imu_gaps = _gap_intervals(imu.t_us, cfg.max_gap_imu_s)
    imu_bad = (t0 < imu.t_us[0]) | (t1 > imu.t_us[-1])
    imu_gap = _overlaps(imu_gaps, t0, t1)
    if len(imu_gaps):
        _warn(seq, "IMU", imu_gaps, int((imu_gap & keep & ~imu_bad).sum()),
              "overlapping them flagged imu_gap (the graph bridges them)")
    if np.any(imu_bad & keep):
        log.warning("%s: %d frame(s) outside the IMU span dropped", seq.name, int((imu_bad & keep).sum()))
    keep &= ~imu_bad

    # Ground truth: labels only, never a reason to drop a frame.
    T_enu, covered = _gt_poses(seq, cfg, r_us)
    gt_bad = ~(covered[:-1] & covered[1:])
    if seq.has_poses("radar") and np.any(gt_bad & keep):
        log.info("%s: %d frame(s) outside the radar ground-truth span have no target", seq.name,
                 int((gt_bad & keep).sum()))

    # Camera: nearest image per radar stamp (camera_for_stamp's rule); gaps are reported.
    cam_us = seq.camera_stamps_us
    cam_idx, cam_off_us = _nearest(cam_us, r_us)
    cam_ok = cam_off_us <= cfg.max_camera_offset_s * US_PER_S
    cam_gaps = _gap_intervals(cam_us, cfg.max_gap_camera_s)
    cam_gap = _overlaps(cam_gaps, t0, t1)
    if len(cam_gaps):
        _warn(seq, "camera", cam_gaps, int((cam_gap & keep).sum()),
              "overlapping them (stamps without an image within max_camera_offset_s are camera-invalid)")

    frames: list[EstimationFrame] = []
    for k in np.nonzero(keep)[0]:
        k = int(k)
        a, b = int(t0[k]), int(t1[k])
        valid = (bool(cam_ok[k]), bool(cam_ok[k + 1]))
        T_rel = relative(T_enu[k], T_enu[k + 1]) if not gt_bad[k] else np.full((4, 4), np.nan)
        frames.append(EstimationFrame(
            sequence=seq.name, index=k, t0_us=a, t1_us=b,
            radar_path0=seq.radar_path(k), radar_path1=seq.radar_path(k + 1),
            camera_path0=seq.camera_path(int(cam_idx[k])) if cam_ok[k] else None,
            camera_path1=seq.camera_path(int(cam_idx[k + 1])) if cam_ok[k + 1] else None,
            camera_valid=valid,
            imu_resampled=resample_imu(imu, a, b, cfg.imu_samples),
            imu_raw=slice_imu(imu, a, b),
            T_rel_gt=T_rel, target=pose_to_vec(T_rel) if not gt_bad[k] else np.full(6, np.nan),
            camera_gap=bool(cam_gap[k]),
            imu_gap=bool(imu_gap[k]),
            follows_gap=not (frames and frames[-1].index == k - 1),
        ))
    return frames
