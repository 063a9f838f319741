"""The engine's network step: one ``RaciNet.step`` per radar frame, with carried state.

The inputs are built as the reader builds them (``resample_imu``, the camera images chosen per
stamp at the network size, the cartesian scans); the LSTM state and the stream cache (the
encodings of the frame's last scan and image, reused as the next frame's first) are carried
from frame to frame and reset by the engine after a gap. The batched path
(:func:`hybrid.engine.inference.predict_sequence`) computes the same step over windows.
"""
from __future__ import annotations

from typing import Any, Optional

import numpy as np
import torch

from hybrid.data.config import DataConfig
from hybrid.data.imu import ImuData, resample_imu
from hybrid.engine.assembly import CameraChoice, Interval
from hybrid.engine.front_end import FrontEndOutput
from hybrid.engine.messages import cartesian_radar

# One network step's output: relative pose (6,) and covariance (6, 6) in network order, whether
# the camera pair was valid, the attention masks {name: (D,)}.
NetworkOutput = FrontEndOutput


class NetworkStep:
    """Runs ``model`` one frame at a time: the RaCI-Net front end
    (:class:`hybrid.engine.front_end.FrontEnd`).

    Args:
        model: a RaciNet in eval mode, on ``device``.
        data_cfg: the reader's settings (camera size, IMU samples per frame).
        T_b_pose: (4, 4) the pose frame seen from the body (``R_pose_body`` of the prior).
        device: torch device of the inputs.
        cache_encodings: carry the stream cache (see ``EstimatorOptions.cache_encodings``).
        measures: what the network measures (:func:`hybrid.bridge.network_measures`).
        name: what to call it (a checkpoint's stem).
    """

    def __init__(self, model: torch.nn.Module, data_cfg: DataConfig, T_b_pose: np.ndarray,
                 device: torch.device, cache_encodings: bool, measures: dict[str, bool],
                 name: str = "raci-net") -> None:
        self.name = name
        self.model = model
        self.data_cfg = data_cfg
        self.device = device
        self.cache_encodings = cache_encodings
        self.measures = dict(measures)
        self.uses_camera = bool(getattr(model.cfg, "use_camera", True))
        self._R_pose_body = np.ascontiguousarray(T_b_pose[:3, :3].T, dtype=np.float32)
        self.reset()

    def reset(self) -> None:
        """Forget the temporal state and the cached encodings (after a gap or a dropped frame)."""
        self.state = None
        self._cache, self._cache_t_us = None, None  # encodings of the scan/image at a stamp

    def forget_state(self) -> None:
        """Forget the temporal state only (the cache is keyed by its stamp and stays valid)."""
        self.state = None

    def prepare_radar(self, t_us: int, scan: Any) -> np.ndarray:
        """The scan as the network reads it: the ``(P, P)`` cartesian image of the config."""
        return cartesian_radar(t_us, scan, self.data_cfg.radar_cart_px, self.data_cfg.radar_cart_res_m)

    def run(self, iv: Interval, imu: ImuData, cameras: tuple[Optional[CameraChoice], ...]
            ) -> NetworkOutput:
        """Relative pose (6,), covariance (6, 6) (network order), whether the camera pair was
        valid, and the attention masks ``{name: (D,)}`` of frame ``iv``; ``cameras``: the
        choices of its two stamps (ignored without camera)."""
        cam_valid, camera = self._camera_input(cameras)
        dev = self.device
        imu_res = resample_imu(imu, iv.t0_us, iv.t1_us, self.data_cfg.imu_samples).astype(np.float32)
        radar = torch.from_numpy(np.stack([iv.radar0, iv.radar1])[None, :, None]).to(dev)
        with torch.no_grad():
            out = self.model.step(radar, camera, torch.from_numpy(imu_res)[None].to(dev),
                                  camera_valid=torch.tensor([cam_valid], dtype=torch.bool, device=dev),
                                  radar_valid=torch.ones(1, 2, dtype=torch.bool, device=dev),
                                  state=self.state,
                                  cache=self._cache if self._cache_t_us == iv.t0_us else None,
                                  frame_dt_s=torch.tensor([(iv.t1_us - iv.t0_us) * 1e-6], device=dev),
                                  R_pose_body=torch.from_numpy(self._R_pose_body).to(dev))
        self.state = out.state
        if self.cache_encodings:  # valid for the next frame that starts at this stamp
            self._cache, self._cache_t_us = out.cache, iv.t1_us
        pose = out.pose[0, 0].double().cpu().numpy()
        cov = out.cov[0, 0].double().cpu().numpy()
        masks = {name: m[0, 0].float().cpu().numpy() for name, m in out.masks.items()}
        return pose, cov, bool(cam_valid[0] and cam_valid[1]), masks

    def _camera_input(self, cameras) -> tuple[list[bool], Optional[torch.Tensor]]:
        """The two stamps' validity flags and the (1, 2, 3, H, W) float image pair in [0, 1]
        (a missing image is black), or None when the model reads no camera."""
        cam_valid = [False, False]
        if not self.uses_camera:
            return cam_valid, None
        h, w = self.data_cfg.camera_height, self.data_cfg.camera_width
        images = []
        for n, c in enumerate(cameras):
            cam_valid[n] = bool(c.ok)
            images.append(c.rgb if cam_valid[n] else np.zeros((h, w, 3), np.uint8))
        chw = np.stack(images).transpose(0, 3, 1, 2).astype(np.float32) / np.float32(255.0)
        return cam_valid, torch.from_numpy(np.ascontiguousarray(chw))[None].to(self.device)
