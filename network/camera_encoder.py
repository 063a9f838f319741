"""Camera encoder: RAFT-style optical flow (trained from scratch) pooled into one feature.

Per estimation frame k (images k and k+1):

1. Feature encoder on every image of the window (each image once) -> ``f`` at 1/8 resolution;
   context encoder on image k -> initial GRU hidden ``h0 = tanh(.)`` and context ``c = relu(.)``.
2. All-pairs correlation ``C = f_k f_k1^T / sqrt(D)`` with a ``camera_corr_levels`` pyramid.
3. ``camera_iters`` updates: ``h(t+1), Δ = Update(h(t), c, C(x + F(t)), F(t))``,
   ``F(t+1) = F(t) + Δ(t)`` (the lookup position is detached, as in RAFT).
4. ``[F, h]`` (flow in 1/8-res pixels and the refined context/hidden features) average-pooled to
   ``camera_pool_hw`` cells, flattened, one FC -> camera feature.
No convex upsampling: the flow is never supervised at full resolution here.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from network.config import ModelConfig
from network.correlation import CorrPyramid
from network.shapes import check_shape
from network.update import UpdateBlock

_FLOW_CH = 2
_DOWNSAMPLE = 8  # feature maps at 1/8 resolution


class _ResBlock(nn.Module):
    """Two 3x3 convs with a (strided) shortcut."""

    def __init__(self, c_in: int, c_out: int, stride: int, norm: bool) -> None:
        super().__init__()

        def norm_layer(c: int) -> nn.Module:
            return nn.InstanceNorm2d(c) if norm else nn.Identity()

        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, padding=1)
        self.norm1, self.norm2 = norm_layer(c_out), norm_layer(c_out)
        self.shortcut = (
            nn.Identity() if stride == 1 and c_in == c_out
            else nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride=stride), norm_layer(c_out))
        )
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.act(self.norm1(self.conv1(x)))
        y = self.act(self.norm2(self.conv2(y)))
        return self.act(self.shortcut(x) + y)


class ImageEncoder(nn.Module):
    """Stem (7x7, /2) and three residual stages (/1, /2, /2) -> ``(S, out_dim, H/8, W/8)``."""

    def __init__(self, channels: tuple[int, int, int], out_dim: int, norm: bool) -> None:
        super().__init__()
        c1, c2, c3 = channels
        self.stem = nn.Sequential(
            nn.Conv2d(3, c1, 7, stride=2, padding=3),
            nn.InstanceNorm2d(c1) if norm else nn.Identity(),
            nn.ReLU(inplace=True),
        )
        self.stages = nn.Sequential(
            _ResBlock(c1, c1, 1, norm), _ResBlock(c1, c2, 2, norm), _ResBlock(c2, c3, 2, norm)
        )
        self.out = nn.Conv2d(c3, out_dim, 1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.out(self.stages(self.stem(images)))


def coords_grid(batch: int, height: int, width: int, like: torch.Tensor) -> torch.Tensor:
    """``(B, 2, h, w)`` pixel coordinates ``[u, v]``."""
    v = torch.arange(height, dtype=like.dtype, device=like.device)
    u = torch.arange(width, dtype=like.dtype, device=like.device)
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    return torch.stack([uu, vv], dim=0).expand(batch, 2, height, width)


class CameraEncoder(nn.Module):
    """RAFT-small-like flow network whose pooled flow and hidden state give the camera feature."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.feature_encoder = ImageEncoder(tuple(cfg.camera_encoder_channels), cfg.camera_fmap_dim, norm=True)
        self.context_encoder = ImageEncoder(
            tuple(cfg.camera_encoder_channels), cfg.camera_hidden_dim + cfg.camera_context_dim, norm=False
        )
        corr_channels = cfg.camera_corr_levels * (2 * cfg.camera_corr_radius + 1) ** 2
        self.update = UpdateBlock(cfg, corr_channels)
        pool_h, pool_w = cfg.camera_pool_hw
        pooled_dim = (_FLOW_CH + cfg.camera_hidden_dim) * pool_h * pool_w
        self.fc = nn.Linear(pooled_dim, cfg.camera_feature_dim)

    def forward(self, camera: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Args: camera ``(B, W+1, 3, H, W)`` RGB in [0, 1].

        Returns:
            feature ``(B, W, camera_feature_dim)``;
            flow ``(B, W, 2, H/8, W/8)`` from image k to image k+1 [1/8-res px].
        """
        feature, flow, _ = self.encode(camera)
        return feature, flow

    def encode(self, camera: torch.Tensor, first_fmap: torch.Tensor | None = None
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`forward` that also returns the feature map ``(B, D, H/8, W/8)`` of the last image
        and accepts ``first_fmap``, the feature map of ``camera[:, 0]`` when the caller already has
        it (streaming: the previous window's last one), which is then not encoded again."""
        cfg = self.cfg
        check_shape("camera", camera, (None, None, 3, cfg.camera_height, cfg.camera_width), "(B, W+1, 3, H, W)")
        batch, n_images = camera.shape[:2]
        n_frames = n_images - 1
        if n_frames < 1:
            raise ValueError(f"camera: expected at least 2 images (W+1 >= 2), got {n_images}")
        images = 2.0 * camera - 1.0  # [0, 1] -> [-1, 1]

        # 1. encoders: features of every image once, context of the first image of each pair
        if first_fmap is None:
            fmaps = self.feature_encoder(images.flatten(0, 1))
            fmaps = fmaps.reshape(batch, n_images, *fmaps.shape[1:])
        else:
            if first_fmap.shape[0] != batch:
                raise ValueError(f"camera: the cached first feature map has batch {first_fmap.shape[0]}, "
                                 f"expected {batch}")
            rest = self.feature_encoder(images[:, 1:].flatten(0, 1))
            fmaps = torch.cat([first_fmap[:, None], rest.reshape(batch, n_frames, *rest.shape[1:])], dim=1)
        fmap1, fmap2 = fmaps[:, :-1].flatten(0, 1), fmaps[:, 1:].flatten(0, 1)  # (B*W, D, h, w)
        hidden, context = torch.split(
            self.context_encoder(images[:, :-1].flatten(0, 1)), [cfg.camera_hidden_dim, cfg.camera_context_dim], 1
        )
        hidden, context = torch.tanh(hidden), torch.relu(context)

        # 2. correlation pyramid
        corr = CorrPyramid(fmap1, fmap2, cfg.camera_corr_levels, cfg.camera_corr_radius)
        coords0 = coords_grid(*corr.shape, like=fmap1)
        coords1 = coords0.clone()

        # 3. iterative flow refinement: F(t+1) = F(t) + Δ(t)
        for _ in range(cfg.camera_iters):
            coords1 = coords1.detach()
            flow = coords1 - coords0
            hidden, delta = self.update(hidden, context, corr.lookup(coords1), flow)
            coords1 = coords1 + delta
        flow = coords1 - coords0

        # 4. pool [flow, hidden] -> FC
        pooled = F.adaptive_avg_pool2d(torch.cat([flow, hidden], dim=1), cfg.camera_pool_hw)
        feature = self.fc(pooled.flatten(1))
        return (feature.reshape(batch, n_frames, -1), flow.reshape(batch, n_frames, *flow.shape[1:]),
                fmaps[:, -1])
