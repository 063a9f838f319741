"""RaCI-Net: radar + camera + IMU encoders, attention fusion, temporal LSTM, pose and covariance heads.

This file only wires the boxes of the paper's figure (one file each): the radar encoder
``model.radar_encoder`` names (``network/radar_encoders/``, read only through the interface of
``network/radar_encoder.py``), ``camera_encoder`` (RAFT-style), ``imu_encoder`` (LSTM),
``fusion``, ``temporal``, ``heads``.

Inputs (dataset shapes with a batch dim; frame k of the window uses scans/images k and k+1):
    radar ``(B, W+1, 1, P, P)`` in [0, 1]; camera ``(B, W+1, 3, H, W)`` in [0, 1];
    imu ``(B, W, S, 6)`` ``[acc_b m/s^2, omega_b rad/s]``; camera_valid, radar_valid ``(B, W+1)`` bool.
A disabled modality (``use_radar`` ... false) may be passed as ``None``.

Missing sensor: a frame whose two images (scans) are not both valid gets its camera (radar)
feature replaced by a learned "missing" embedding (``missing_camera: zeros`` -> zeros for the
camera); invalid images/scans are zeroed before encoding so that non-finite pixels cannot reach
the output; the flags ``[camera_valid, radar_valid]`` of each frame are passed to the fusion.
"""
from __future__ import annotations

import torch
from torch import nn

from network.camera_encoder import CameraEncoder
from network.config import FusionMode, MissingCamera, ModelConfig, PosePrior, RadarPriorTranslation
from network.fusion import N_FLAGS, ConcatFusion, SoftFusion, TwoStageAttentionFusion
from network.heads import POSE_DIM, CovarianceHead, PoseHead
from network.imu_encoder import IMU_CHANNELS, ImuEncoder
from network.inliers import N_QUALITY, InlierClassifier, InlierFit
from network.outputs import FrameFeatures, RaciNetOutput, StreamCache, cached_entry, frame_valid
from network.prior import gyro_rotation_prior
from network.radar_correlation import N_CORRELATION_QUALITY, CorrelationFit, model_correlation
from network.radar_encoders import make_radar_encoder
from network.shapes import check_floating, check_shape
from network.temporal import TemporalLSTM, TemporalState

_FUSIONS = {FusionMode.TWO_STAGE: TwoStageAttentionFusion, FusionMode.SOFT: SoftFusion, FusionMode.CONCAT: ConcatFusion}


class RaciNet(nn.Module):
    """RaCI-Net with a covariance head on the attention masks. See the module docstring."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        dims: dict[str, int] = {}
        if cfg.use_imu:
            self.imu_encoder = ImuEncoder(cfg)
            dims["imu"] = cfg.imu_hidden_dim
        if cfg.use_radar:
            self.radar_encoder = make_radar_encoder(cfg)
            self.missing_radar = nn.Parameter(torch.zeros(self.radar_encoder.feature_dim))
            dims["radar"] = self.radar_encoder.feature_dim
        if cfg.use_camera:
            self.camera_encoder = CameraEncoder(cfg)
            self.missing_camera = nn.Parameter(
                torch.zeros(cfg.camera_feature_dim), requires_grad=cfg.missing_camera is MissingCamera.LEARNED
            )
            dims["camera"] = cfg.camera_feature_dim
        self.prior = PosePrior(cfg.pose_prior)
        self.correlate = (self.prior is PosePrior.IMU_RADAR
                          and RadarPriorTranslation(cfg.radar_prior_translation) is RadarPriorTranslation.CORRELATION)
        self.n_quality = ((N_QUALITY + (N_CORRELATION_QUALITY if self.correlate else 0))
                          if self.prior is PosePrior.IMU_RADAR else 0)
        if self.prior is not PosePrior.NONE:
            # R_pose_body of the training data's calibration; a caller passes its own per call.
            self.register_buffer("R_pose_body", torch.eye(3))
        if self.prior is PosePrior.IMU_RADAR:
            if not self.radar_encoder.gives_matches:
                raise ValueError(f"pose_prior=imu_radar needs a radar encoder that gives matches; "
                                 f"model.radar_encoder={cfg.radar_encoder.value!r} gives none")
            half_m = 0.5 * cfg.radar_px * cfg.radar_res_m
            self.radar_inliers = InlierClassifier(
                cfg.radar_inlier_hidden_dim, cfg.radar_max_range_m or half_m * 2 ** 0.5)
        self.fusion = _FUSIONS[FusionMode(cfg.fusion)](dims, cfg.attention_hidden_dim,
                                                       n_flags=N_FLAGS + self.n_quality)
        self.temporal = TemporalLSTM(self.fusion.out_dim, cfg.temporal_hidden_dim, cfg.temporal_layers)
        prior_dim = POSE_DIM + self.n_quality if self.prior is not PosePrior.NONE else 0
        self.pose_head = PoseHead(cfg.temporal_hidden_dim + prior_dim, cfg.pose_head_hidden_dim,
                                  residual=self.prior is not PosePrior.NONE,
                                  refine_rotation=cfg.pose_prior_refine_rotation)
        cov_in_dim = self.fusion.mask_dim or self.fusion.out_dim  # concat fusion: no masks -> fused feature
        self.covariance_head = CovarianceHead(
            cov_in_dim + self.n_quality, cfg.covariance_head_hidden_dim, cfg.covariance, cfg.log_var_min,
            cfg.log_var_max,
        )

    def set_pose_frame_rotation(self, R_pose_body: torch.Tensor) -> None:
        """Store the calibration's ``R_pose_body`` ``(3, 3)`` (used when a call passes none)."""
        if self.prior is PosePrior.NONE:
            return
        R = torch.as_tensor(R_pose_body, dtype=self.R_pose_body.dtype)
        check_shape("R_pose_body", R, (3, 3), "(3, 3)")
        if not torch.allclose(R @ R.T, torch.eye(3, dtype=R.dtype), atol=1e-5) or torch.det(R) < 0:
            raise ValueError(f"R_pose_body: expected a rotation matrix, got {R.tolist()}")
        self.R_pose_body.copy_(R)

    # ------------------------------------------------------------------ inputs
    def _window(
        self, radar: torch.Tensor | None, camera: torch.Tensor | None, imu: torch.Tensor | None
    ) -> tuple[int, int, torch.Tensor]:
        """Batch size, window length W and a reference tensor (device/dtype) from the inputs."""
        cfg = self.cfg
        needed = {"radar": (cfg.use_radar, radar, 1), "camera": (cfg.use_camera, camera, 1), "imu": (cfg.use_imu, imu, 0)}
        sizes = {}
        for name, (used, x, extra) in needed.items():
            if not used:
                continue
            if x is None:
                raise ValueError(f"{name}: required by the config (use_{name}=true) but got None")
            if not isinstance(x, torch.Tensor) or x.dim() < 2:
                raise TypeError(f"{name}: expected a batched tensor, got {type(x).__name__}")
            check_floating(name, x)
            sizes[name] = (x.shape[0], x.shape[1] - extra, x)
        batches = {n: s[0] for n, s in sizes.items()}
        windows = {n: s[1] for n, s in sizes.items()}
        if len(set(batches.values())) > 1 or len(set(windows.values())) > 1:
            raise ValueError(
                f"inputs disagree on batch/window: batch {batches}, frames W {windows} "
                "(radar/camera carry W+1 scans/images, imu W frames)"
            )
        batch, n_frames, ref = next(iter(sizes.values()))
        if n_frames < 1:
            raise ValueError(f"expected at least one frame (W >= 1), got W={n_frames}")
        return batch, n_frames, ref

    @staticmethod
    def _valid(name: str, valid: torch.Tensor | None, batch: int, n_frames: int, ref: torch.Tensor) -> torch.Tensor:
        if valid is None:
            return torch.ones(batch, n_frames + 1, dtype=torch.bool, device=ref.device)
        check_shape(name, valid, (batch, n_frames + 1), "(B, W+1)")
        if valid.dtype != torch.bool:
            raise TypeError(f"{name}: expected a bool tensor (B, W+1), got dtype {valid.dtype}")
        return valid.to(ref.device)

    # ------------------------------------------------------------------ encoders
    def encode_frames(
        self,
        radar: torch.Tensor | None,
        camera: torch.Tensor | None,
        imu: torch.Tensor | None,
        camera_valid: torch.Tensor | None = None,
        radar_valid: torch.Tensor | None = None,
        cache: StreamCache | None = None,
        frame_dt_s: torch.Tensor | None = None,
        R_pose_body: torch.Tensor | None = None,
    ) -> FrameFeatures:
        """Run the enabled encoders; each scan and image of the window is encoded once (the first
        ones not at all when ``cache`` has them). With ``model.radar_prior_translation=correlation``
        also the scans' correlation at the gyro's yaw (which needs ``frame_dt_s``)."""
        batch, n_frames, ref = self._window(radar, camera, imu)
        camera_valid = self._valid("camera_valid", camera_valid, batch, n_frames, ref)
        radar_valid = self._valid("radar_valid", radar_valid, batch, n_frames, ref)
        camera_ok, radar_ok = frame_valid(camera_valid), frame_valid(radar_valid)
        features: dict[str, torch.Tensor] = {}
        radar_out, flow = None, None
        out_cache = StreamCache(None, None, None, None)
        if self.cfg.use_imu:
            features["imu"] = self.imu_encoder(imu)
        if self.cfg.use_radar:
            radar = torch.where(radar_valid[:, :, None, None, None], radar, torch.zeros_like(radar))
            first = cached_entry(cache.radar, cache.radar_valid, radar_valid[:, 0]) if cache else None
            radar_out = self.radar_encoder(radar, first=first)
            features["radar"] = torch.where(radar_ok[..., None], radar_out.feature, self.missing_radar)
            out_cache.radar, out_cache.radar_valid = radar_out.last_scan, radar_valid[:, -1]
        if self.cfg.use_camera:
            camera = torch.where(camera_valid[:, :, None, None, None], camera, torch.zeros_like(camera))
            first_fmap = cached_entry(cache.camera_fmap, cache.camera_valid, camera_valid[:, 0]) if cache else None
            camera_feature, flow, last_fmap = self.camera_encoder.encode(camera, first_fmap=first_fmap)
            features["camera"] = torch.where(camera_ok[..., None], camera_feature, self.missing_camera)
            out_cache.camera_fmap, out_cache.camera_valid = last_fmap, camera_valid[:, -1]
        flags = torch.stack([camera_ok, radar_ok], dim=-1).to(ref.dtype)
        correlation = self._radar_correlation(radar, imu, frame_dt_s, R_pose_body) if self.correlate else None
        return FrameFeatures(features=features, flags=flags, radar=radar_out, camera_flow=flow, cache=out_cache,
                             radar_correlation=correlation)

    def _gyro_prior(self, imu: torch.Tensor | None, frame_dt_s: torch.Tensor | None,
                    R_pose_body: torch.Tensor | None) -> torch.Tensor:
        """``[roll, pitch, yaw]`` ``(B, W, 3)`` of the integrated gyro in the pose frame."""
        if frame_dt_s is None or imu is None:
            raise ValueError(f"pose_prior={self.prior.value}: forward needs imu and frame_dt_s (B, W) [s]")
        check_shape("frame_dt_s", frame_dt_s, tuple(imu.shape[:2]), "(B, W)")
        return gyro_rotation_prior(imu, frame_dt_s.to(imu.dtype),
                                   self.R_pose_body if R_pose_body is None else R_pose_body.to(imu.device))

    def _radar_correlation(self, radar: torch.Tensor, imu: torch.Tensor | None, frame_dt_s: torch.Tensor | None,
                           R_pose_body: torch.Tensor | None) -> CorrelationFit:
        """The shift of each scan pair ``(B, W+1, 1, P, P)`` at the gyro's yaw (``network.radar_correlation``)."""
        yaw = self._gyro_prior(imu, frame_dt_s, R_pose_body)[..., 2]
        return model_correlation(self.cfg, radar[:, :-1, 0], radar[:, 1:, 0], yaw)

    # ------------------------------------------------------------------ model
    def forward(
        self,
        radar: torch.Tensor | None,
        camera: torch.Tensor | None,
        imu: torch.Tensor | None,
        camera_valid: torch.Tensor | None = None,
        radar_valid: torch.Tensor | None = None,
        state: TemporalState | None = None,
        cache: StreamCache | None = None,
        frame_dt_s: torch.Tensor | None = None,
        R_pose_body: torch.Tensor | None = None,
    ) -> RaciNetOutput:
        """A window of W frames; ``state`` carries the temporal LSTM across consecutive windows,
        ``cache`` (the previous output's) the encodings of a shared first scan and image.

        With a pose prior (``model.pose_prior``) the gyro integration needs ``frame_dt_s``
        ``(B, W)`` [s] (``network.prior.frame_dt_from_stamps``) and uses ``R_pose_body``
        ``(3, 3)`` or ``(B, 3, 3)`` (default: the stored buffer)."""
        # encoders (each scan / image once)
        frames = self.encode_frames(radar, camera, imu, camera_valid, radar_valid, cache, frame_dt_s, R_pose_body)
        return self.predict(frames, imu, frame_dt_s, R_pose_body, state)

    def _pose_prior(self, frames: FrameFeatures, imu: torch.Tensor | None, frame_dt_s: torch.Tensor | None,
                    R_pose_body: torch.Tensor | None) -> tuple[torch.Tensor | None, InlierFit | None]:
        """The prior pose ``(B, W, 6)`` (None without a prior) and the radar inlier fit."""
        if self.prior is PosePrior.NONE:
            return None, None
        rpy = self._gyro_prior(imu, frame_dt_s, R_pose_body)
        t_mean = self.pose_head.pose_mean[:3].expand(*rpy.shape[:-1], 3)
        if self.prior is PosePrior.IMU:
            return torch.cat([t_mean, rpy], dim=-1), None
        radar = frames.radar
        matches = radar.matches
        fit = self.radar_inliers(matches.keypoints_m, matches.pseudo_m, matches.evidence, rpy[..., 2],
                                 radar.pose[..., 2])
        radar_ok = frames.flags[..., 1:2] > 0.5
        t_xy = fit.translation
        if self.correlate:
            if frames.radar_correlation is None:
                raise ValueError("radar_prior_translation=correlation: the frames carry no radar correlation "
                                 "(encode_frames needs imu and frame_dt_s)")
            t_xy = frames.radar_correlation.translation
            fit.quality = torch.cat([fit.quality, frames.radar_correlation.quality], dim=-1)
        t_radar = torch.cat([t_xy, t_mean[..., 2:]], dim=-1)
        fit.quality = torch.where(radar_ok, fit.quality, torch.zeros_like(fit.quality))
        return torch.cat([torch.where(radar_ok, t_radar, t_mean), rpy], dim=-1), fit

    def predict(self, frames: FrameFeatures, imu: torch.Tensor | None = None,
                frame_dt_s: torch.Tensor | None = None, R_pose_body: torch.Tensor | None = None,
                state: TemporalState | None = None) -> RaciNetOutput:
        """Fusion, temporal model and heads on encoder outputs (:meth:`encode_frames`; staged
        training runs them on cached, frozen encodings)."""
        prior, fit = self._pose_prior(frames, imu, frame_dt_s, R_pose_body)
        flags = frames.flags if fit is None else torch.cat([frames.flags, fit.quality], dim=-1)
        # fusion: z = [z¯_I; z¯_M; z¯_V]
        fused, masks = self.fusion(frames.features, flags)
        # temporal model over consecutive frames
        hidden, state = self.temporal(fused, state)
        # heads: pose [t, r] (a residual on the prior); covariance from the attention masks
        if prior is None:
            pose = self.pose_head(hidden)
        else:
            head = self.pose_head
            extra = [(prior - head.pose_mean) / head.pose_std] + ([fit.quality] if fit is not None else [])
            pose = head(torch.cat([hidden] + extra, dim=-1), prior)
        cov_input = torch.cat(list(masks.values()), dim=-1) if masks else fused
        if fit is not None:
            cov_input = torch.cat([cov_input, fit.quality], dim=-1)
        log_var, cov = self.covariance_head(cov_input)
        if not self.training and any(v != 1.0 for v in self.cfg.covariance_sigma_scale):
            # validation-split calibration: Σ' = S Σ S, S = diag(covariance_sigma_scale)
            s = torch.tensor(self.cfg.covariance_sigma_scale, dtype=cov.dtype, device=cov.device)
            cov = cov * s[:, None] * s[None, :]
            log_var = log_var + 2.0 * torch.log(s)
        radar = frames.radar
        matches = radar.matches if radar is not None else None
        return RaciNetOutput(
            pose=pose, log_var=log_var, cov=cov, masks=masks,
            radar_pose_aux=radar.pose if radar is not None else None,
            state=state, flags=frames.flags, cache=frames.cache,
            radar_keypoints_m=matches.keypoints_m if matches is not None else None,
            radar_pseudo_m=matches.pseudo_m if matches is not None else None,
            camera_flow=frames.camera_flow,
            prior_pose=prior,
            radar_inlier_logits=fit.logits if fit is not None else None,
            prior_quality=fit.quality if fit is not None else None,
            radar=radar,
        )

    def step(
        self,
        radar_pair: torch.Tensor | None,
        camera_pair: torch.Tensor | None,
        imu: torch.Tensor | None,
        camera_valid: torch.Tensor | None = None,
        radar_valid: torch.Tensor | None = None,
        state: TemporalState | None = None,
        cache: StreamCache | None = None,
        frame_dt_s: torch.Tensor | None = None,
        R_pose_body: torch.Tensor | None = None,
    ) -> RaciNetOutput:
        """One streaming frame: radar_pair ``(B, 2, 1, P, P)``, camera_pair ``(B, 2, 3, H, W)``,
        imu ``(B, S, 6)``, valid flags ``(B, 2)``, frame_dt_s ``(B,)`` [s] (needed with a pose
        prior). Returns a :class:`RaciNetOutput` with ``W = 1``
        (index ``[:, 0]``) and the state and cache to pass to the next call (the cache only when
        the next frame's first scan and image are this frame's second ones)."""
        cfg = self.cfg
        if radar_pair is not None and cfg.use_radar:
            check_shape("radar_pair", radar_pair, (None, 2, 1, cfg.radar_px, cfg.radar_px), "(B, 2, 1, P, P)")
        if camera_pair is not None and cfg.use_camera:
            check_shape("camera_pair", camera_pair, (None, 2, 3, cfg.camera_height, cfg.camera_width), "(B, 2, 3, H, W)")
        if imu is not None and cfg.use_imu:
            check_shape("imu", imu, (None, cfg.imu_samples, IMU_CHANNELS), "(B, S, 6)")
            imu = imu[:, None]
        if frame_dt_s is not None:
            frame_dt_s = frame_dt_s.reshape(-1, 1)
        return self.forward(radar_pair, camera_pair, imu, camera_valid, radar_valid, state, cache,
                            frame_dt_s=frame_dt_s, R_pose_body=R_pose_body)

    def encoder_parameters(self) -> dict[str, int]:
        """Number of parameters per block (for the benchmark and logs)."""
        blocks = {
            "radar_encoder": getattr(self, "radar_encoder", None),
            "camera_encoder": getattr(self, "camera_encoder", None),
            "imu_encoder": getattr(self, "imu_encoder", None),
            "fusion": self.fusion, "temporal": self.temporal,
            "pose_head": self.pose_head, "covariance_head": self.covariance_head,
            "radar_inliers": getattr(self, "radar_inliers", None),
        }
        counts = {n: sum(p.numel() for p in b.parameters()) for n, b in blocks.items() if b is not None}
        counts["total"] = sum(p.numel() for p in self.parameters())
        return counts
