"""RAFT all-pairs correlation volume with a pooled pyramid and a radius lookup."""
from __future__ import annotations

import torch
import torch.nn.functional as F

from network.shapes import check_shape


class CorrPyramid:
    """All-pairs correlation ``C(x1, x2) = <f1(x1), f2(x2)> / sqrt(D)`` pooled ``levels`` times.

    Built once per image pair; :meth:`lookup` samples a ``(2r+1)^2`` window around the current
    correspondence on every level (the radius is in pixels of that level).
    """

    def __init__(self, fmap1: torch.Tensor, fmap2: torch.Tensor, levels: int, radius: int) -> None:
        """Args: fmap1, fmap2 ``(B, D, h, w)`` feature maps at 1/8 resolution."""
        check_shape("fmap1", fmap1, (None, None, None, None), "(B, D, h, w)")
        check_shape("fmap2", fmap2, tuple(fmap1.shape), "(B, D, h, w)")
        batch, dim, height, width = fmap1.shape
        self.radius = radius
        corr = fmap1.flatten(2).transpose(1, 2) @ fmap2.flatten(2) / dim ** 0.5  # (B, hw, hw)
        corr = corr.reshape(batch * height * width, 1, height, width)
        self.pyramid = [corr]
        for _ in range(levels - 1):
            corr = F.avg_pool2d(corr, 2, stride=2)
            self.pyramid.append(corr)
        self.shape = (batch, height, width)

    @property
    def channels(self) -> int:
        """Output channels of :meth:`lookup`: ``levels * (2r+1)^2``."""
        return len(self.pyramid) * (2 * self.radius + 1) ** 2

    def lookup(self, coords1: torch.Tensor) -> torch.Tensor:
        """Args: coords1 ``(B, 2, h, w)`` ``[u, v]`` positions in image 2 (1/8-res pixels).

        Returns ``(B, levels * (2r+1)^2, h, w)``.
        """
        batch, height, width = self.shape
        r = self.radius
        offsets = torch.arange(-r, r + 1, dtype=coords1.dtype, device=coords1.device)
        dv, du = torch.meshgrid(offsets, offsets, indexing="ij")
        window = torch.stack([du, dv], dim=-1).reshape(1, 2 * r + 1, 2 * r + 1, 2)
        centre = coords1.permute(0, 2, 3, 1).reshape(batch * height * width, 1, 1, 2)
        out = []
        for level, corr in enumerate(self.pyramid):
            lvl_h, lvl_w = corr.shape[-2:]
            uv = centre / 2 ** level + window  # (BHW, 2r+1, 2r+1, 2) in level pixels
            grid = torch.stack([2 * uv[..., 0] / (lvl_w - 1) - 1, 2 * uv[..., 1] / (lvl_h - 1) - 1], -1)
            sampled = F.grid_sample(corr, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
            out.append(sampled.reshape(batch, height, width, -1))
        return torch.cat(out, dim=-1).permute(0, 3, 1, 2).contiguous()
