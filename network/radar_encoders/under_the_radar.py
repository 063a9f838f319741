"""Under the Radar (UNet, keypoints, softmax matcher, weighted SVD) + the paper's post-processor:
the default radar encoder (``model.radar_encoder: under_the_radar``).

Per estimation frame k (scans k and k+1 of the window):

1. UNet on every scan of the window (each scan once): encoder maps, a detector decoder (raw
   logits, fed to the spatial softmax) and a score decoder (sigmoid).
2. Descriptors: all encoder maps resized to the matching map (stride ``radar_match_stride``),
   concatenated and L2-normalised (``sum(radar_unet_channels)`` channels).
3. Keypoints of scan k by spatial softmax over ``radar_patch_px`` patches; softmax matcher
   (temperature 0.01) against scan k+1's descriptor map -> pseudo-points.
4. Match weight ``w_i = s_k(kp_i) * s_k1(pseudo_i) * (1 + cos(d_i, d'_i)) / 2`` (keypoint score,
   pseudo-point score, descriptor similarity mapped to [0, 1]).
5. Weighted Kabsch in metres: ``p_k ≈ R p_k1 + t``, i.e. ``T_k_k1`` in the radar frame, returned
   as the auxiliary output ``[t_x, t_y, yaw]`` (x forward, y right, yaw about z down).
6. Post-processor (paper): per keypoint the row ``[Δdesc_i, Δx_i, Δy_i, Δθ_i]`` with
   ``Δ(x, y) = pseudo - keypoint`` [m] and ``Δθ = atan2(Δy, Δx)``; ``Δdesc`` is the change of a
   learned 1x1 projection of the descriptors to ``radar_desc_proj_channels`` channels (the raw
   248-channel difference would make the FC ``N * 251`` wide). The ``N`` rows are flattened and
   one FC gives the radar feature.

The rows do not contain the match weights, so the score decoder (and the similarity term) learn
only through the auxiliary SVD pose loss (``losses.raci_loss(radar_aux_weight > 0)``). The
optional correspondence loss (``network.kabsch.radar_match_loss``, not in the paper) supervises
each pseudo-point with its true position instead of only the pooled SVD pose. The encoder's own
training term (:meth:`UnderTheRadar.auxiliary_loss`, ``train.aux_radar_descriptor_weight``) is
the matcher's cross-entropy against the true target cell (:func:`radar_descriptor_loss`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from network.config import ModelConfig
from network.kabsch import (metres_to_pixel, pixel_to_metres, position_in_next_scan, safe_atan2,
                            weighted_kabsch_2d)
from network.keypoints import sample_at, softmax_match, spatial_softmax_keypoints
from network.radar_encoder import MatchEvidence, RadarEncoder, RadarFrames, RadarMatches
from network.shapes import check_shape

NAME = "under_the_radar"


class _DoubleConv(nn.Sequential):
    """Two 3x3 conv + LeakyReLU (no normalisation: radar power is kept absolute)."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__(
            nn.Conv2d(c_in, c_out, 3, padding=1), nn.LeakyReLU(0.1, inplace=True),
            nn.Conv2d(c_out, c_out, 3, padding=1), nn.LeakyReLU(0.1, inplace=True),
        )


class _Decoder(nn.Module):
    """UNet decoder from the encoder pyramid back to full resolution, then a 1x1 head to 1 map."""

    def __init__(self, channels: tuple[int, ...]) -> None:
        super().__init__()
        self.blocks = nn.ModuleList(
            _DoubleConv(channels[level + 1] + channels[level], channels[level])
            for level in range(len(channels) - 1)
        )
        self.head = nn.Conv2d(channels[0], 1, 1)

    def forward(self, pyramid: list[torch.Tensor]) -> torch.Tensor:
        x = pyramid[-1]
        for level in reversed(range(len(pyramid) - 1)):
            skip = pyramid[level]
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = self.blocks[level](torch.cat([x, skip], dim=1))
        return self.head(x)


class RadarUNet(nn.Module):
    """UNet with one encoder and two decoders (detector logits, sigmoid scores)."""

    def __init__(self, channels: tuple[int, ...]) -> None:
        super().__init__()
        c_in = (1,) + tuple(channels[:-1])
        self.encoder = nn.ModuleList(_DoubleConv(a, b) for a, b in zip(c_in, channels))
        self.detector_decoder = _Decoder(channels)
        self.score_decoder = _Decoder(channels)

    def forward(self, scans: torch.Tensor) -> tuple[list[torch.Tensor], torch.Tensor, torch.Tensor]:
        """``(S, 1, P, P)`` -> (encoder maps at strides 1, 2, 4 ..., detector logits
        ``(S, 1, P, P)``, scores ``(S, 1, P, P)`` in [0, 1])."""
        pyramid = []
        x = scans
        for level, block in enumerate(self.encoder):
            x = block(x if level == 0 else F.max_pool2d(x, 2))
            pyramid.append(x)
        return pyramid, self.detector_decoder(pyramid), torch.sigmoid(self.score_decoder(pyramid))


def descriptor_map(pyramid: list[torch.Tensor], size_px: int) -> torch.Tensor:
    """All encoder maps resized to ``(size_px, size_px)``, concatenated, L2-normalised.

    Returns ``(S, sum(C_l), size_px, size_px)``.
    """
    resized = []
    for fmap in pyramid:
        if fmap.shape[-1] > size_px:
            resized.append(F.adaptive_avg_pool2d(fmap, size_px))
        elif fmap.shape[-1] < size_px:
            resized.append(F.interpolate(fmap, size=(size_px, size_px), mode="bilinear", align_corners=False))
        else:
            resized.append(fmap)
    return F.normalize(torch.cat(resized, dim=1), dim=1)


@dataclass
class ScanEncoding:
    """Per-scan UNet outputs of ``N`` scans (what a frame needs of each of its two scans).

    Streaming reuses the second scan's encoding of frame k as the first of frame k+1
    (``RadarFrames.last_scan``), so each scan goes through the UNet once.
    """

    desc: torch.Tensor  # (N, C, h, w) L2-normalised descriptors at the matching stride
    desc_small: torch.Tensor  # (N, c_red, h, w) learned projection for the post-processor
    det_logits: torch.Tensor  # (N, 1, P, P)
    scores: torch.Tensor  # (N, 1, P, P)

    def fields(self) -> tuple[torch.Tensor, ...]:
        return (self.desc, self.desc_small, self.det_logits, self.scores)


@dataclass
class UnderTheRadarFrames(RadarFrames):
    """:class:`RadarFrames` plus what only this encoder's own tests and loss read."""

    keypoints_uv: torch.Tensor | None = None  # (B, W, N, 2) keypoints of scan k [px]
    pseudo_uv: torch.Tensor | None = None  # (B, W, N, 2) their matches in scan k+1 [px]
    # (desc_kp (B*W, N, C), target descriptor maps (B*W, C, h, w)): what the descriptor loss
    # (radar_descriptor_loss) classifies the true target cell with
    match_descriptors: tuple[torch.Tensor, torch.Tensor] | None = None


class _Window:
    """Index helpers of a window of ``B`` x ``W+1`` scans flattened to ``B*(W+1)``."""

    def __init__(self, batch: int, n_scans: int) -> None:
        self.batch, self.n_scans, self.n_frames = batch, n_scans, n_scans - 1

    def _split(self, x: torch.Tensor) -> torch.Tensor:
        return x.reshape(self.batch, self.n_scans, *x.shape[1:])

    def src(self, x: torch.Tensor) -> torch.Tensor:  # scans 0..W-1 -> (B*W, ...)
        return self._split(x)[:, :-1].reshape(self.batch * self.n_frames, *x.shape[1:])

    def tgt(self, x: torch.Tensor) -> torch.Tensor:  # scans 1..W -> (B*W, ...)
        return self._split(x)[:, 1:].reshape(self.batch * self.n_frames, *x.shape[1:])

    def last(self, x: torch.Tensor) -> torch.Tensor:  # scan W -> (B, ...)
        return self._split(x)[:, -1]

    def frames(self, x: torch.Tensor, *shape: int) -> torch.Tensor:  # (B*W, ...) -> (B, W, ...)
        return x.reshape(self.batch, self.n_frames, *shape)


class UnderTheRadar(RadarEncoder):
    """Under the Radar + post-processor -> radar feature and auxiliary SVD pose."""

    name = NAME
    gives_matches = True

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.feature_dim = cfg.radar_feature_dim
        desc_channels = sum(cfg.radar_unet_channels)
        row_dim = cfg.radar_desc_proj_channels + 3  # [Δdesc, Δx, Δy, Δθ]
        self.unet = RadarUNet(tuple(cfg.radar_unet_channels))
        self.desc_proj = nn.Conv2d(desc_channels, cfg.radar_desc_proj_channels, 1)
        self.post_fc = nn.Linear(cfg.radar_keypoints * row_dim, cfg.radar_feature_dim)

    def encode_scans(self, scans: torch.Tensor) -> ScanEncoding:
        """Steps 1-2 for ``(N, 1, P, P)`` scans."""
        side = self.cfg.radar_px
        pyramid, det_logits, scores = self.unet(scans)
        desc = descriptor_map(pyramid, side // self.cfg.radar_match_stride)  # (N, C, h, w)
        return ScanEncoding(desc=desc, desc_small=self.desc_proj(desc), det_logits=det_logits, scores=scores)

    def _encode_window(self, radar: torch.Tensor, first: ScanEncoding | None) -> ScanEncoding:
        """Steps 1-2 for every scan of the window, each once (``first``: scan 0's, if known)."""
        side = self.cfg.radar_px
        batch, n_scans = radar.shape[:2]
        if first is None:
            return self.encode_scans(radar.reshape(batch * n_scans, 1, side, side))
        if first.det_logits.shape[0] != batch:
            raise ValueError(f"radar: the cached first scan has batch {first.det_logits.shape[0]}, "
                             f"expected {batch}")
        n_frames = n_scans - 1
        rest = self.encode_scans(radar[:, 1:].reshape(batch * n_frames, 1, side, side))
        return ScanEncoding(*(
            torch.cat([a[:, None], b.reshape(batch, n_frames, *b.shape[1:])], dim=1).flatten(0, 1)
            for a, b in zip(first.fields(), rest.fields())
        ))

    def forward(self, radar: torch.Tensor, first: Any = None) -> UnderTheRadarFrames:
        """Args: radar ``(B, W+1, 1, P, P)`` cartesian scans in [0, 1]; ``first``: the encoding
        of ``radar[:, 0]`` when the caller already has it (the previous window's ``last_scan``),
        which is then not encoded again."""
        cfg = self.cfg
        side = cfg.radar_px
        check_shape("radar", radar, (None, None, 1, side, side), "(B, W+1, 1, P, P)")
        batch, n_scans = radar.shape[:2]
        if n_scans < 2:
            raise ValueError(f"radar: expected at least 2 scans (W+1 >= 2), got {n_scans}")
        win = _Window(batch, n_scans)
        enc = self._encode_window(radar, first)  # 1-2. UNet and descriptors, each scan once
        kp_uv, kp_score = spatial_softmax_keypoints(enc.det_logits, enc.scores, cfg.radar_patch_px)
        kp_uv, kp_score = win.src(kp_uv), win.src(kp_score)
        m = self._match(enc, win, kp_uv, kp_score)  # 3-5. matches and the weighted SVD
        feature = self._post_process(enc, win, kp_uv, m["pseudo_uv"], m["kp_m"], m["pseudo_m"])  # 6.

        n_kp = cfg.radar_keypoints
        evidence = MatchEvidence(*(win.frames(x, n_kp) for x in (
            kp_score, m["pseudo_score"], m["similarity"], m["spread_m"], m["lse"], m["in_range"])))
        matches = RadarMatches(keypoints_m=win.frames(m["kp_m"], n_kp, 2), pseudo_m=win.frames(m["pseudo_m"], n_kp, 2),
                               weights=win.frames(m["weights"], n_kp), evidence=evidence)
        return UnderTheRadarFrames(
            feature=win.frames(feature, -1),
            pose=win.frames(m["pose"], 3),
            matches=matches,
            last_scan=ScanEncoding(*(win.last(x) for x in enc.fields())),
            keypoints_uv=win.frames(kp_uv, n_kp, 2),
            pseudo_uv=win.frames(m["pseudo_uv"], n_kp, 2),
            match_descriptors=(m["desc_kp"], win.tgt(enc.desc)),
        )

    def _match(self, enc: ScanEncoding, win: _Window, kp_uv: torch.Tensor, kp_score: torch.Tensor
               ) -> dict[str, torch.Tensor]:
        """Steps 3-5 on ``(B*W, ...)`` frames: the keypoints of scan k matched into scan k+1,
        their weights, and the weighted SVD ``p_k = R p_k1 + t`` (``T_k_k1``, radar frame)."""
        cfg = self.cfg
        side = cfg.radar_px
        # 3. keypoints of scan k matched into scan k+1
        desc_kp = F.normalize(sample_at(win.src(enc.desc), kp_uv, side), dim=-1)
        match = softmax_match(
            desc_kp, win.tgt(enc.desc), cfg.radar_match_stride, cfg.radar_match_temperature, cfg.radar_match_chunk,
            with_stats=True,
        )
        pseudo_uv = match[..., :2]
        desc_pseudo = F.normalize(sample_at(win.tgt(enc.desc), pseudo_uv, side), dim=-1)

        # 4. match weights from scores and descriptor similarity
        pseudo_score = sample_at(win.tgt(enc.scores), pseudo_uv, side)[..., 0]
        similarity = 0.5 * (1.0 + (desc_kp * desc_pseudo).sum(-1))
        weights = kp_score * pseudo_score * similarity  # (B*W, N)

        # 5. weighted SVD: p_k = R p_k1 + t  (T_k_k1, radar frame)
        kp_m = pixel_to_metres(kp_uv, side, cfg.radar_res_m)
        pseudo_m = pixel_to_metres(pseudo_uv, side, cfg.radar_res_m)
        if cfg.radar_max_range_m > 0:  # no returns beyond the sensor's range: no keypoints there
            in_range = (kp_m.norm(dim=-1) <= cfg.radar_max_range_m).to(weights.dtype)
            weights = weights * in_range
        else:
            in_range = torch.ones_like(weights)
        return {"pseudo_uv": pseudo_uv, "desc_kp": desc_kp, "pseudo_score": pseudo_score,
                "similarity": similarity, "weights": weights, "kp_m": kp_m, "pseudo_m": pseudo_m,
                "in_range": in_range, "pose": weighted_kabsch_2d(pseudo_m, kp_m, weights),
                "spread_m": (match[..., 2] + 1e-6).sqrt() * cfg.radar_res_m, "lse": match[..., 3]}

    def _post_process(self, enc: ScanEncoding, win: _Window, kp_uv: torch.Tensor, pseudo_uv: torch.Tensor,
                      kp_m: torch.Tensor, pseudo_m: torch.Tensor) -> torch.Tensor:
        """Step 6: the rows ``[Δdesc, Δx, Δy, Δθ]`` flattened -> FC -> ``(B*W, feature_dim)``."""
        side = self.cfg.radar_px
        delta_desc = sample_at(win.tgt(enc.desc_small), pseudo_uv, side) - sample_at(win.src(enc.desc_small), kp_uv, side)
        delta_m = pseudo_m - kp_m
        delta_theta = safe_atan2(delta_m[..., 1], delta_m[..., 0])
        rows = torch.cat([delta_desc, delta_m, delta_theta[..., None]], dim=-1)  # (B*W, N, c_red+3)
        return self.post_fc(rows.flatten(1))

    def auxiliary_loss(self, frames: RadarFrames, radar_target: torch.Tensor) -> torch.Tensor | None:
        """The matcher's target-cell cross-entropy (:func:`radar_descriptor_loss`)."""
        cfg, m = self.cfg, frames.matches
        return radar_descriptor_loss(m.keypoints_m, m.evidence.lse, *frames.match_descriptors, radar_target,
                                     cfg.radar_px, cfg.radar_res_m, cfg.radar_match_temperature,
                                     m.evidence.in_range)


def radar_descriptor_loss(
    keypoints_m: torch.Tensor,
    lse: torch.Tensor,
    desc_kp: torch.Tensor,
    desc_map_tgt: torch.Tensor,
    target: torch.Tensor,
    radar_px: int,
    res_m: float,
    temperature: float,
    in_range: torch.Tensor | None = None,
) -> torch.Tensor:
    """Cross-entropy of the softmax matcher against the true target cell (Under the Radar / HERO).

    The matcher's logits of keypoint ``i`` over the target cells are ``d_i · D_j / T``; the
    loss is ``-log p_i(true) = logsumexp_j(d_i · D_j / T) - d_i · D(u_i) / T`` with ``D(u_i)`` the
    (bilinear, re-normalised) target descriptor at the keypoint's true position ``u_i`` in scan
    k+1 (from the true motion). It teaches each descriptor to single out its own cell, not only
    a soft-argmax near it. Averaged over the keypoints whose true position stays in the image
    (and within range, ``in_range``).

    Args:
        keypoints_m: ``(B, W, N, 2)`` keypoints of scan k [m]; lse ``(B, W, N)`` the matcher's
            logsumexp (``MatchEvidence.lse``); desc_kp ``(B*W, N, C)``, desc_map_tgt
            ``(B*W, C, h, w)`` (``UnderTheRadarFrames.match_descriptors``); target ``(B, W, 3)``
            ``[t_x, t_y, yaw]`` of ``T_k_k1``; in_range ``(B, W, N)`` or None.
    """
    batch, n_frames, n_kp = lse.shape
    true_k1 = position_in_next_scan(keypoints_m, target)  # (B, W, N, 2)
    half_m = 0.5 * radar_px * res_m
    valid = (true_k1.abs() < half_m).all(-1).to(lse.dtype)
    if in_range is not None:
        valid = valid * in_range
    uv = metres_to_pixel(true_k1, radar_px, res_m).reshape(batch * n_frames, n_kp, 2)
    d_true = F.normalize(sample_at(desc_map_tgt, uv, radar_px), dim=-1)
    logit_true = (desc_kp * d_true).sum(-1).reshape(batch, n_frames, n_kp) / temperature
    ce = lse - logit_true
    return (ce * valid).sum() / valid.sum().clamp(min=1.0)


def make(cfg: ModelConfig) -> UnderTheRadar:
    return UnderTheRadar(cfg)
