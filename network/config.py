"""RaCI-Net sizes and options (owned by network/).

Every size of the network lives here; modules read them and derive the rest as named
expressions. The defaults are the CPU scale (``configs/default.yaml`` repeats them explicitly);
``configs/paper.yaml`` holds the Boreas/GPU scale.

``radar_px``, ``radar_res_m``, ``camera_height``, ``camera_width`` and ``imu_samples`` must equal
the data config (``DataConfig.radar_cart_px`` ...); the application checks that, not this module.

Validation errors are ``ValueError`` (network/ does not import hybrid/); the config loader wraps
them into ``ConfigError``.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from network.radar_encoders import REGISTRY as RADAR_ENCODERS


class FusionMode(str, enum.Enum):
    """Which fusion block joins the modality features."""

    TWO_STAGE = "two_stage"  # self- then cross-attention (milliEgo / RaCI-Net)
    SOFT = "soft"  # one sigmoid(Linear(concat)) mask (Chen et al. 2019)
    CONCAT = "concat"  # plain concatenation, no mask


class CovarianceMode(str, enum.Enum):
    """Form of the predicted 6x6 relative-pose covariance."""

    DIAG = "diag"  # 6 log-variances
    FULL = "full"  # Cholesky factor: 6 log-variances of its diagonal + 15 off-diagonal entries


class PosePrior(str, enum.Enum):
    """What the pose head refines (``network.prior``).

    ``none`` is the paper's pure regression. ``imu``: the rotation of the frame's integrated gyro
    (in the pose frame), the translation from the training mean. ``imu_radar``: that rotation and
    the radar translation of a weighted fit of the matches at the gyro's yaw (radar frame only).
    """

    NONE = "none"
    IMU = "imu"
    IMU_RADAR = "imu_radar"


class RadarPriorTranslation(str, enum.Enum):
    """Where the ``imu_radar`` prior takes its translation from.

    ``votes``: the consensus of the keypoint matches at the gyro's yaw (``network.inliers``).
    ``correlation``: the peak of the dense cross-correlation of the two scans at that yaw
    (``network.radar_correlation``); the match fit's quality still goes to the heads.
    """

    VOTES = "votes"
    CORRELATION = "correlation"


# Which radar encoder (``network/radar_encoders/``): one member per name of its registry.
RadarEncoderName = enum.Enum("RadarEncoderName", {name: name for name in RADAR_ENCODERS}, type=str)


class MissingCamera(str, enum.Enum):
    """What replaces the camera feature of a frame whose image pair is not valid."""

    LEARNED = "learned"  # a learned "missing" embedding
    ZEROS = "zeros"  # zeros


@dataclass(frozen=True)
class ModelConfig:
    """All sizes and switches of RaCI-Net.

    Geometry of the inputs (must equal the data config):
        radar_px: side P of the cartesian radar image (P, P) [px].
        radar_res_m: cartesian radar resolution [m/px].
        camera_height, camera_width: camera image size [px] (multiples of 8).
        imu_samples: IMU samples per estimation frame.
    """

    # --- inputs (must equal the data config) ---
    radar_px: int = 256
    camera_height: int = 256
    camera_width: int = 320
    imu_samples: int = 48
    radar_res_m: float = 0.5

    # --- modality switches (ablations) ---
    use_radar: bool = True
    use_camera: bool = True
    use_imu: bool = True

    # --- radar encoder: which one (network/radar_encoders/), its feature size ---
    radar_encoder: RadarEncoderName = RadarEncoderName("under_the_radar")
    radar_feature_dim: int = 128
    # --- Under the Radar's sizes (network/radar_encoders/under_the_radar.py) ---
    radar_unet_channels: tuple[int, ...] = (4, 8, 16, 32)  # one entry per UNet level
    radar_patch_px: int = 16  # keypoint patch side; N = (radar_px / radar_patch_px)^2 keypoints
    radar_match_temperature: float = 0.01
    # The dense matcher compares every keypoint with every cell of the target descriptor map.
    # radar_match_stride > 1 matches against a map downsampled by that factor (cost / stride^2);
    # radar_match_chunk bounds the keypoints matched at once (0 = all); chunks are recomputed in
    # backward (activation checkpointing), so peak memory is chunk x cells, not N x cells.
    radar_match_stride: int = 2
    radar_match_chunk: int = 64
    radar_desc_proj_channels: int = 4  # Δdesc channels after a learned 1x1 projection
    # Keypoints farther than this from the radar get weight 0 (no returns there: the image
    # corners lie beyond the sensor's range); 0 = no range mask.
    radar_max_range_m: float = 0.0
    radar_inlier_hidden_dim: int = 16

    # --- camera encoder (RAFT-small-like, from scratch) ---
    camera_encoder_channels: tuple[int, int, int] = (16, 24, 32)  # stem/layer1, layer2, layer3
    camera_fmap_dim: int = 64  # feature-encoder output channels (at 1/8 resolution)
    camera_hidden_dim: int = 32  # ConvGRU hidden channels (from the context encoder)
    camera_context_dim: int = 32  # context channels fed to every GRU step
    camera_motion_dim: int = 32  # motion-encoder output channels (before the flow is appended)
    camera_corr_levels: int = 3
    camera_corr_radius: int = 2
    camera_iters: int = 3
    camera_pool_hw: tuple[int, int] = (4, 4)  # flow + hidden features pooled to this grid
    camera_feature_dim: int = 128
    missing_camera: MissingCamera = MissingCamera.LEARNED

    # --- IMU encoder ---
    imu_hidden_dim: int = 64
    imu_layers: int = 1

    # --- fusion, temporal model, heads ---
    fusion: FusionMode = FusionMode.TWO_STAGE
    attention_hidden_dim: int = 64  # hidden width of each attention-mask MLP
    temporal_hidden_dim: int = 128
    temporal_layers: int = 1
    pose_head_hidden_dim: int = 64
    pose_prior: PosePrior = PosePrior.NONE
    # With a prior: false keeps the prior's rotation (the integrated gyro) as it is and lets
    # the head refine only the translation.
    pose_prior_refine_rotation: bool = True
    radar_prior_translation: RadarPriorTranslation = RadarPriorTranslation.VOTES
    radar_correlation_max_shift_m: float = 12.0  # largest translation the correlation searches [m]
    covariance: CovarianceMode = CovarianceMode.DIAG
    covariance_head_hidden_dim: int = 64
    log_var_min: float = -12.0  # clamp of predicted log-variances [log m^2 / log rad^2]
    log_var_max: float = 4.0
    # Calibration of the predicted covariance, fitted on the validation split after training
    # (benchmarks/calibrate_covariance.py): each predicted sigma of [x, y, z, roll, pitch, yaw]
    # is multiplied by its factor at inference (eval mode; training sees the head's own). It
    # absorbs what per-frame NLL cannot see: the lateral sigma the head learned is a third of the
    # lateral errors, and the errors of consecutive frames are correlated (lag-1 autocorrelation
    # 0.5-0.8), so a sum of frames varies (1 + rho) / (1 - rho) times more than independent ones.
    covariance_sigma_scale: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)

    @property
    def rotation_from_gyro(self) -> bool:
        """Whether the predicted rotation is the integrated gyro's, unrefined: then it is not a
        measurement of the radar's, and a factor graph that holds the IMU must not count it."""
        return self.pose_prior is not PosePrior.NONE and not self.pose_prior_refine_rotation

    def __post_init__(self) -> None:
        self._convert_choices()
        problems = self._radar_problems() + self._camera_problems() + self._head_problems()
        if problems:
            raise ValueError("; ".join(problems))

    def _convert_choices(self) -> None:
        """Plain strings of the choices (when constructed directly) into their enums, lists into
        tuples; an unknown choice raises at once (its one line names the known ones)."""
        for name, enum_cls in (("fusion", FusionMode), ("covariance", CovarianceMode),
                               ("missing_camera", MissingCamera),
                               ("pose_prior", PosePrior),
                               ("radar_prior_translation", RadarPriorTranslation),
                               ("radar_encoder", RadarEncoderName)):
            value = getattr(self, name)
            if not isinstance(value, enum_cls):
                try:
                    object.__setattr__(self, name, enum_cls(value))
                except ValueError as err:
                    choices = [m.value for m in enum_cls]
                    raise ValueError(f"model.{name}: {value!r} is not one of {choices}") from err
        for name in ("radar_unet_channels", "camera_encoder_channels", "camera_pool_hw",
                     "covariance_sigma_scale"):
            object.__setattr__(self, name, tuple(getattr(self, name)))

    def _radar_problems(self) -> list[str]:
        problems: list[str] = []
        if not (self.use_radar or self.use_camera or self.use_imu):
            problems.append("at least one of use_radar, use_camera, use_imu must be true")
        levels = len(self.radar_unet_channels)
        if levels < 1 or any(c < 1 for c in self.radar_unet_channels):
            problems.append(f"radar_unet_channels must be positive, got {self.radar_unet_channels}")
        elif self.radar_px % (2 ** (levels - 1)) != 0:
            problems.append(
                f"radar_px={self.radar_px} must be divisible by 2^(levels-1)={2 ** (levels - 1)}"
            )
        if self.radar_patch_px < 1 or self.radar_px % self.radar_patch_px != 0:
            problems.append(
                f"radar_px={self.radar_px} must be a multiple of radar_patch_px={self.radar_patch_px}"
            )
        if self.radar_match_stride < 1 or self.radar_px % self.radar_match_stride != 0:
            problems.append(
                f"radar_px={self.radar_px} must be a multiple of "
                f"radar_match_stride={self.radar_match_stride}"
            )
        if self.radar_match_chunk < 0:
            problems.append(f"radar_match_chunk must be >= 0, got {self.radar_match_chunk}")
        if self.radar_max_range_m < 0.0:
            problems.append(f"radar_max_range_m must be >= 0 m (0: no mask), got {self.radar_max_range_m}")
        if self.pose_prior is not PosePrior.NONE and not self.use_imu:
            problems.append(f"pose_prior={self.pose_prior.value} needs use_imu (the gyro gives its rotation)")
        if self.pose_prior is PosePrior.IMU_RADAR and not self.use_radar:
            problems.append("pose_prior=imu_radar needs use_radar (the radar fit gives its translation)")
        if not self.radar_correlation_max_shift_m > 0:
            problems.append(f"radar_correlation_max_shift_m must be > 0, got {self.radar_correlation_max_shift_m}")
        if self.radar_res_m <= 0.0:
            problems.append(f"radar_res_m must be > 0 m/px, got {self.radar_res_m}")
        if self.radar_match_temperature <= 0.0:
            problems.append(f"radar_match_temperature must be > 0, got {self.radar_match_temperature}")
        return problems

    def _camera_problems(self) -> list[str]:
        problems: list[str] = []
        if self.camera_height % 8 or self.camera_width % 8:
            problems.append(
                f"camera size {self.camera_height}x{self.camera_width} px must be multiples of 8"
            )
        else:
            coarsest = min(self.camera_height, self.camera_width) // 8 // 2 ** (self.camera_corr_levels - 1)
            if self.camera_corr_levels < 1 or coarsest < 2:
                problems.append(
                    f"camera_corr_levels={self.camera_corr_levels} leaves a coarsest correlation "
                    f"level of {coarsest} px at {self.camera_height}x{self.camera_width}; need >= 2"
                )
        if self.camera_iters < 1:
            problems.append(f"camera_iters must be >= 1, got {self.camera_iters}")
        if self.camera_corr_radius < 0:
            problems.append(f"camera_corr_radius must be >= 0, got {self.camera_corr_radius}")
        return problems

    def _head_problems(self) -> list[str]:
        problems: list[str] = []
        if self.imu_samples < 1:
            problems.append(f"imu_samples must be >= 1, got {self.imu_samples}")
        scale = self.covariance_sigma_scale
        if len(scale) != 6 or not all(math.isfinite(v) and v > 0 for v in scale):
            problems.append(f"covariance_sigma_scale must be 6 finite numbers > 0 "
                            f"[x, y, z, roll, pitch, yaw], got {list(scale)}")
        if self.log_var_min >= self.log_var_max:
            problems.append(
                f"log_var_min={self.log_var_min} must be < log_var_max={self.log_var_max}"
            )
        for name in (
            "radar_desc_proj_channels", "radar_feature_dim", "camera_fmap_dim", "camera_hidden_dim",
            "camera_context_dim", "camera_motion_dim", "camera_feature_dim", "imu_hidden_dim",
            "imu_layers", "attention_hidden_dim", "temporal_hidden_dim", "temporal_layers",
            "pose_head_hidden_dim", "covariance_head_hidden_dim", "radar_inlier_hidden_dim",
        ):
            if getattr(self, name) < 1:
                problems.append(f"{name} must be >= 1, got {getattr(self, name)}")
        return problems

    # --- derived sizes ---
    @property
    def radar_keypoints(self) -> int:
        """N = (radar_px / radar_patch_px)^2 keypoints per scan."""
        return (self.radar_px // self.radar_patch_px) ** 2
