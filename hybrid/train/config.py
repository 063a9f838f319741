"""Training settings (owned by hybrid/train/). Defaults follow the paper (DESIGN §2)."""
from __future__ import annotations

from dataclasses import dataclass


# The top-level modules of network.RaciNet that staged training can copy from a checkpoint.
MODEL_MODULES = ("radar_encoder", "camera_encoder", "imu_encoder", "fusion", "temporal", "pose_head",
                 "covariance_head", "radar_inliers")
STAGES = ("full", "heads")


def split_init_entry(entry: str) -> tuple[str, tuple[str, ...] | None]:
    """``"PATH"`` -> ``(PATH, None)``; ``"PATH:mod+mod"`` -> ``(PATH, (mod, mod))``.

    The text after the last ``:`` is a module list only when it looks like one (no path
    separator), so a path that itself holds a ``:`` still works without a list.
    """
    path, sep, tail = entry.rpartition(":")
    if not sep or not path or "/" in tail or "\\" in tail or tail.endswith((".pt", ".pth")):
        return entry, None
    modules = tuple(m.strip() for m in tail.split("+") if m.strip())
    unknown = [m for m in modules if m not in MODEL_MODULES]
    if unknown or not modules:
        raise ValueError(f"train.init_from entry {entry!r}: unknown module(s) {unknown or [tail]} after ':'; "
                         f"expected some of {list(MODEL_MODULES)}")
    return path, modules


@dataclass(frozen=True)
class TrainConfig:
    """Settings of ``hybrid train``.

    lr, batch_size, epochs: the paper's Adam 1e-4, batch 8, 15 epochs.
    loss_lambda: λ of the loss weights ``w_i = 1 / (|mean_i| + λ std_i)`` (DESIGN §2).
    nll_warmup_epochs: epochs of weighted MSE before the Gaussian NLL of the covariance head
        starts (TLIO-style); ``>= epochs`` trains the pose only.
    nll_weight: weight of the NLL term after the warm-up.
    nll_detach_pose: after the warm-up, train the pose with the weighted MSE and the covariance
        head with the NLL of the detached pose (``network.losses.raci_loss``), instead of
        replacing the MSE by the NLL.
    aux_radar_weight: weight of the Under-the-Radar SVD loss (0 disables it).
    aux_radar_match_weight: weight of the radar correspondence loss
        (``network.kabsch.radar_match_loss``: each keypoint's pseudo-point against its true
        position from the ground-truth motion; not in the paper, 0 disables it). It gives the
        matcher a per-keypoint signal instead of the SVD's 3 numbers per frame.
    aux_camera_photometric_weight: weight of the self-supervised photometric loss of the camera
        encoder's flow (``network.photometric``: image k+1 warped back by the flow against image
        k, plus edge-aware smoothness; not in the paper, 0 disables it).
    aux_radar_inlier_weight: weight of the radar inlier classification loss
        (``network.inliers.inlier_loss``, each match against the true motion's label); used only
        by a model with ``pose_prior=imu_radar`` and ``data.pose_frame=radar``.
    aux_radar_descriptor_weight: weight of the radar encoder's own loss
        (``RadarEncoder.auxiliary_loss``; Under the Radar's is the matcher's target-cell
        cross-entropy, ``network.radar_encoders.under_the_radar.radar_descriptor_loss``, HERO
        style; full stage only).
    stage: ``full`` trains the whole network end to end; ``heads`` runs the (frozen) encoders
        once over the data and trains the fusion, temporal model, heads and radar inlier
        classifier on the cached encodings (``hybrid/train/heads_stage.py``), ~1000x cheaper per
        window. Start it from trained encoders with ``init_from``.
    heads_cache: file keeping the heads stage's encodings between runs ("" = none); reused when
        the encoders' weights, the data settings and the drives are the same, else rewritten.
    lr_warmup_steps: Adam steps of linear learning-rate warm-up (0 = none).
    autocast_bf16: full stage: forward and loss under ``torch.autocast`` in bfloat16 (for a GPU;
        the weighted SVD, the inlier fit and the gyro integration stay in float32/float64).
    max_windows_per_epoch: cap on training windows per epoch (0 = all), for CPU budgets.
    device: ``auto`` (CUDA when present), ``cpu`` or ``cuda[:N]``.
    init_from: checkpoints whose ``init_modules`` weights start this run (empty = random init);
        staged training, e.g. encoders pretrained by single-sensor runs (an IMU-only run is
        ~100x cheaper per window than the full model). Each module may come from one of them;
        modules none has keep their random init; ignored with ``--resume``. An entry
        ``PATH:module+module`` takes only those modules from that checkpoint (instead of
        ``init_modules``), e.g. ``[runs/camera-photo/best.pt:camera_encoder,
        runs/raci/best.pt:radar_encoder+imu_encoder+fusion+temporal+pose_head+covariance_head]``
        to fine-tune a trained model with another run's camera encoder.
    """

    lr: float = 1e-4
    batch_size: int = 8
    epochs: int = 15
    seed: int = 0
    loss_lambda: float = 1.0
    nll_warmup_epochs: int = 5
    nll_weight: float = 1.0
    nll_detach_pose: bool = False
    aux_radar_weight: float = 0.1
    aux_radar_match_weight: float = 0.0
    aux_camera_photometric_weight: float = 0.0
    aux_radar_inlier_weight: float = 1.0
    aux_radar_descriptor_weight: float = 0.0
    stage: str = "full"
    lr_warmup_steps: int = 0
    heads_cache: str = ""
    autocast_bf16: bool = False
    weight_decay: float = 0.0
    grad_clip_norm: float = 10.0
    max_windows_per_epoch: int = 0
    num_workers: int = 0
    threads: int = 0  # torch CPU threads; 0 = torch default
    device: str = "auto"
    val_chunk: int = 16  # frames per forward pass when running a validation sequence
    val_max_sequences: int = 0  # validate on the first N sequences of val/ (0 = all)
    log_every: int = 10
    init_from: tuple[str, ...] = ()
    init_modules: tuple[str, ...] = ("radar_encoder", "camera_encoder", "imu_encoder")

    def __post_init__(self) -> None:
        if not self.lr > 0:
            raise ValueError(f"train.lr must be > 0, got {self.lr}")
        if not self.nll_weight > 0:
            raise ValueError(f"train.nll_weight must be > 0, got {self.nll_weight}")
        for name in ("batch_size", "epochs", "val_chunk", "log_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"train.{name} must be >= 1, got {getattr(self, name)}")
        unknown = [m for m in self.init_modules if m not in MODEL_MODULES]
        if unknown:
            raise ValueError(f"train.init_modules: unknown module(s) {unknown}; "
                             f"expected some of {list(MODEL_MODULES)}")
        for entry in self.init_from:
            split_init_entry(entry)  # raises on an unknown module
        if self.stage not in STAGES:
            raise ValueError(f"train.stage: {self.stage!r} is not one of {list(STAGES)}")
        for name in ("aux_radar_weight", "aux_radar_match_weight", "aux_camera_photometric_weight",
                     "aux_radar_inlier_weight", "aux_radar_descriptor_weight"):
            if getattr(self, name) < 0:
                raise ValueError(f"train.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("nll_warmup_epochs", "max_windows_per_epoch", "num_workers", "threads",
                     "val_max_sequences", "lr_warmup_steps"):
            if getattr(self, name) < 0:
                raise ValueError(f"train.{name} must be >= 0, got {getattr(self, name)}")
