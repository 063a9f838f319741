"""Training/evaluation dataset: windows of W consecutive estimation frames (ARCHITECTURE.md).

An item covers W frames = W + 1 radar stamps ``k .. k + W``::

    radar        (W+1, 1, P, P) float32 [0, 1]  cartesian radar (polar_to_cartesian)
    camera       (W+1, 3, H, W) float32 [0, 1]  RGB, resized to the configured size
    camera_valid (W+1,) bool                    an image within max_camera_offset_s of the stamp
    radar_valid  (W+1,) bool                    scan decoded (False: unreadable, image zeros)
    imu          (W, n, 6) float32              [acc_b(3), omega_b(3)], body frame
    target       (W, 6) float32                 [x, y, z, roll, pitch, yaw] of T_k_k1
    t_us         (W+1,) int64                   radar stamps
    R_pose_body  (3, 3) float32                 rotation of the IMU (body) frame in the pose frame
    sequence     str, index int                 where the window starts

The image of radar stamp ``k`` is the camera image closest to it, so frame (k, k+1) uses images
k and k+1. Windows never cross a dropped frame (``EstimationFrame.follows_gap``) nor hold a
frame without a ground-truth target or with an IMU gap. Images are read
per item (never held in memory); a corrupt radar/camera file gives a zero image with its valid
flag False and a logged warning, so a single bad file does not stop a training run.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from hybrid.data.camera import read_camera_png
from hybrid.data.config import DataConfig, PoseFrame
from hybrid.data.frames import EstimationFrame, build_frames
from hybrid.data.radar import decode_radar_png, polar_to_cartesian
from hybrid.data.sequence import BoreasSequence
from hybrid.errors import DataError

log = logging.getLogger(__name__)


def window_starts(frames: Sequence[EstimationFrame], window: int, stride: int) -> list[int]:
    """Start positions (into ``frames``) of the windows of ``window`` consecutive frames."""
    starts: list[int] = []
    run_start = 0

    def unusable(f: EstimationFrame) -> bool:  # IMU gap inside, or no ground-truth target
        return f.imu_gap or not f.has_target

    for i in range(len(frames) + 1):
        if i == len(frames) or (i > run_start and (frames[i].follows_gap or unusable(frames[i]))):
            starts.extend(range(run_start, i - window + 1, stride))
            run_start = i + 1 if i < len(frames) and unusable(frames[i]) else i
        elif unusable(frames[i]):  # first frame of a run: never train on it
            run_start = i + 1
    return starts


def pose_body_rotation(seq: BoreasSequence, cfg: DataConfig) -> np.ndarray:
    """``R_pose_body`` (3, 3) float32: the body (IMU) frame's rotation in the targets' pose frame
    (the radar's, ``R_radar_applanix``, or the body itself); the network's gyro prior needs it."""
    if cfg.pose_frame is PoseFrame.APPLANIX:
        return np.eye(3, dtype=np.float32)
    return np.ascontiguousarray(seq.calib.T_applanix_radar[:3, :3].T, dtype=np.float32)


class FrameWindowDataset(Dataset):
    """Windows of ``window`` consecutive estimation frames over one or more sequences.

    Args:
        sequences: sequence folders or :class:`BoreasSequence` objects.
        cfg: reader settings (sizes, IMU handling, gaps).
        window: frames per item (default ``cfg.window``).
        stride: frames between consecutive window starts (default ``cfg.stride``).
    """

    def __init__(self, sequences: Sequence[BoreasSequence | str | Path], cfg: DataConfig,
                 window: int | None = None, stride: int | None = None) -> None:
        self.cfg = cfg
        self.window = int(window if window is not None else cfg.window)
        self.stride = int(stride if stride is not None else cfg.stride)
        if self.window < 1 or self.stride < 1:
            raise DataError(f"FrameWindowDataset: window and stride must be >= 1, got "
                            f"{self.window}, {self.stride}")
        self.sequences = [s if isinstance(s, BoreasSequence) else BoreasSequence(s, cfg)
                          for s in sequences]
        self.frames = [build_frames(seq, cfg) for seq in self.sequences]
        self._items = [(s, start) for s, frames in enumerate(self.frames)
                       for start in window_starts(frames, self.window, self.stride)]

    def __len__(self) -> int:
        return len(self._items)

    def _radar_image(self, seq: BoreasSequence, path: Path) -> tuple[np.ndarray, bool]:
        px = self.cfg.radar_cart_px
        try:
            scan = decode_radar_png(path, seq.range_res_m, seq.radar_bins)
        except DataError as err:
            log.warning("radar scan unusable, marked invalid: %s", err)
            return np.zeros((px, px), np.float32), False
        return polar_to_cartesian(scan, px, self.cfg.radar_cart_res_m), True

    def _camera_image(self, path: Path | None, valid: bool) -> tuple[np.ndarray, bool]:
        h, w = self.cfg.camera_height, self.cfg.camera_width
        if path is None or not valid:
            return np.zeros((h, w, 3), np.uint8), False
        try:
            return read_camera_png(path, h, w), True
        except DataError as err:
            log.warning("camera image unusable, marked invalid: %s", err)
            return np.zeros((h, w, 3), np.uint8), False

    def __getitem__(self, i: int) -> dict[str, Any]:
        s, start = self._items[i]
        return self.load_window(s, start, self.window)

    def load_window(self, s: int, start: int, length: int) -> dict[str, Any]:
        """The item of frames ``start .. start+length-1`` of sequence ``s`` (any length; used to
        run whole sequences in order, see ``hybrid.engine.inference``)."""
        seq, frames = self.sequences[s], self.frames[s][start:start + length]
        if not frames:
            raise DataError(f"{seq.root}: no frames at {start}..{start + length - 1}")
        t_us = [frames[0].t0_us] + [f.t1_us for f in frames]
        radar_paths = [frames[0].radar_path0] + [f.radar_path1 for f in frames]
        camera_paths = [frames[0].camera_path0] + [f.camera_path1 for f in frames]
        # Stamp j is the end of frame j-1 and the start of frame j: valid only if valid in both.
        cam_flags = [frames[0].camera_valid[0]]
        for j in range(1, len(frames)):
            cam_flags.append(frames[j - 1].camera_valid[1] and frames[j].camera_valid[0])
        cam_flags.append(frames[-1].camera_valid[1])

        radar, radar_valid = zip(*(self._radar_image(seq, p) for p in radar_paths))
        camera, camera_valid = zip(*(self._camera_image(p, v) for p, v in zip(camera_paths, cam_flags)))
        camera_chw = np.stack(camera).transpose(0, 3, 1, 2).astype(np.float32) / np.float32(255.0)
        return {
            "radar": torch.from_numpy(np.stack(radar)[:, None]),
            "camera": torch.from_numpy(np.ascontiguousarray(camera_chw)),
            "camera_valid": torch.tensor(camera_valid, dtype=torch.bool),
            "radar_valid": torch.tensor(radar_valid, dtype=torch.bool),
            "imu": torch.from_numpy(np.stack([f.imu_resampled for f in frames]).astype(np.float32)),
            "target": torch.from_numpy(np.stack([f.target for f in frames]).astype(np.float32)),
            "t_us": torch.tensor(t_us, dtype=torch.int64),
            "R_pose_body": torch.from_numpy(pose_body_rotation(seq, self.cfg)),
            "sequence": seq.name,
            "index": int(frames[0].index),
        }


def collate(items: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Batch items: tensors stacked on a new leading dim B; ``sequence`` a list, ``index`` (B,)."""
    if not items:
        raise DataError("collate: empty batch")
    out: dict[str, Any] = {}
    for key, value in items[0].items():
        values = [item[key] for item in items]
        if isinstance(value, torch.Tensor):
            out[key] = torch.stack(values)
        elif isinstance(value, int):
            out[key] = torch.tensor(values, dtype=torch.int64)
        else:
            out[key] = list(values)
    return out
