"""What RaCI-Net needs from a radar encoder: the one interface between an encoder and the rest.

A radar encoder turns a window of ``W+1`` cartesian scans ``(B, W+1, 1, P, P)`` into one
:class:`RadarFrames` per window:

* ``feature`` ``(B, W, feature_dim)``: the radar input of the fusion, one vector per frame;
* ``last_scan``: the encoder's own encoding of scan ``W`` (opaque to everyone else); the stream
  cache hands it back as ``first`` of the next window, so each scan is encoded once;
* ``pose`` ``(B, W, 3)`` or None: the encoder's own ``[t_x, t_y, yaw]`` of ``T_k_k1`` in the
  radar frame [m, m, rad] (``RaciNetOutput.radar_pose_aux``: the auxiliary pose loss and the
  inlier fit's yaw check);
* ``matches`` (:class:`RadarMatches`) or None: point correspondences between scans k and k+1
  with what each says about itself (the ``imu_radar`` prior's translation votes and its inlier
  classifier, the correspondence and inlier losses, the viewer's match capture).

An encoder that gives matches sets :attr:`RadarEncoder.gives_matches` (the ``imu_radar`` pose
prior needs them) and fills both ``pose`` and ``matches``. Training terms of the encoder's own
(beyond the pose and match losses every matching encoder shares) come from
:meth:`RadarEncoder.auxiliary_loss`. Nothing outside the encoder's file reads more than this.

The encoders live in ``network/radar_encoders/``, one file each, chosen by
``model.radar_encoder`` (:func:`network.radar_encoders.make_radar_encoder`).
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, ClassVar

import torch
from torch import nn


@dataclass
class MatchEvidence:
    """What each match of a frame says about itself (``network.inliers`` classifies from it).

    All ``(B, W, N)``: keypoint score, pseudo-point score, descriptor similarity in [0, 1], the
    softmax spread around the pseudo-point (``sqrt`` of its variance) [m], the logsumexp of the
    match logits, and the range mask (1 where the keypoint lies within ``radar_max_range_m``).
    """

    kp_score: torch.Tensor
    pseudo_score: torch.Tensor
    similarity: torch.Tensor
    spread_m: torch.Tensor
    lse: torch.Tensor
    in_range: torch.Tensor

    def fields(self) -> tuple[torch.Tensor, ...]:
        return (self.kp_score, self.pseudo_score, self.similarity, self.spread_m, self.lse, self.in_range)


@dataclass
class RadarMatches:
    """Correspondences of the ``N`` keypoints of scan k in scan k+1, per frame."""

    keypoints_m: torch.Tensor  # (B, W, N, 2) keypoints of scan k, [x, y] in its radar frame [m]
    pseudo_m: torch.Tensor  # (B, W, N, 2) their matches in scan k+1's radar frame [m]
    weights: torch.Tensor  # (B, W, N) the weight of each match in the encoder's pose fit
    evidence: MatchEvidence


# the names of the plain tensors of a RadarFrames (what the heads stage caches)
_POSE, _KEYPOINTS, _PSEUDO, _WEIGHTS = "pose_aux", "keypoints_m", "pseudo_m", "match_weights"


@dataclass
class RadarFrames:
    """A radar encoder's output for a window of ``W`` frames (module docstring)."""

    feature: torch.Tensor  # (B, W, feature_dim)
    pose: torch.Tensor | None = None  # (B, W, 3) [t_x, t_y, yaw] of T_k_k1, radar frame
    matches: RadarMatches | None = None
    last_scan: Any = None  # the encoder's encoding of scan W, passed back as ``first``

    def tensors(self) -> dict[str, torch.Tensor]:
        """``pose`` and ``matches`` as plain named tensors (empty without them)."""
        out: dict[str, torch.Tensor] = {}
        if self.pose is not None:
            out[_POSE] = self.pose
        if self.matches is not None:
            m = self.matches
            out.update({_KEYPOINTS: m.keypoints_m, _PSEUDO: m.pseudo_m, _WEIGHTS: m.weights})
            out.update({f.name: getattr(m.evidence, f.name) for f in fields(MatchEvidence)})
        return out

    @classmethod
    def from_tensors(cls, feature: torch.Tensor, tensors: dict[str, torch.Tensor]) -> RadarFrames:
        """The inverse of :meth:`tensors` (other keys of ``tensors`` are ignored)."""
        matches = None
        if _KEYPOINTS in tensors:
            evidence = MatchEvidence(*(tensors[f.name] for f in fields(MatchEvidence)))
            matches = RadarMatches(tensors[_KEYPOINTS], tensors[_PSEUDO], tensors[_WEIGHTS], evidence)
        return cls(feature=feature, pose=tensors.get(_POSE), matches=matches)


class RadarEncoder(nn.Module):
    """The base of every radar encoder (module docstring).

    Subclasses set :attr:`name` (the ``model.radar_encoder`` value), :attr:`gives_matches` and
    ``feature_dim`` (in ``__init__``), and implement :meth:`forward`.
    """

    name: ClassVar[str] = ""
    gives_matches: ClassVar[bool] = False
    feature_dim: int

    def forward(self, radar: torch.Tensor, first: Any = None) -> RadarFrames:  # pragma: no cover - abstract
        """Args: radar ``(B, W+1, 1, P, P)`` cartesian scans in [0, 1]; ``first``: the
        ``last_scan`` of the previous window when it is ``radar[:, 0]`` (then not encoded again)."""
        raise NotImplementedError

    def auxiliary_loss(self, frames: RadarFrames, radar_target: torch.Tensor) -> torch.Tensor | None:
        """The encoder's own training term against the true motion ``radar_target`` ``(B, W, 3)``
        ``[t_x, t_y, yaw]`` of ``T_k_k1`` (weighted by ``train.aux_radar_descriptor_weight``);
        None when it has none."""
        del frames, radar_target
        return None
