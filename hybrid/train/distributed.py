"""Distributed (DDP) context from the torchrun environment; a no-op for single-process runs."""
from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistContext:
    """Rank/world of this process. ``world_size == 1`` means no process group."""

    rank: int = 0
    local_rank: int = 0
    world_size: int = 1

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @staticmethod
    def from_env() -> "DistContext":
        """Read torchrun's RANK / LOCAL_RANK / WORLD_SIZE (absent: single process)."""
        world = int(os.environ.get("WORLD_SIZE", "1"))
        return DistContext(rank=int(os.environ.get("RANK", "0")),
                           local_rank=int(os.environ.get("LOCAL_RANK", "0")), world_size=world)

    def init(self, device: torch.device) -> None:
        """Start the process group: NCCL on CUDA, gloo on CPU."""
        if self.enabled and not dist.is_initialized():
            dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")

    def barrier(self) -> None:
        if self.enabled and dist.is_initialized():
            dist.barrier()

    def all_reduce_mean(self, value: float) -> float:
        if not (self.enabled and dist.is_initialized()):
            return value
        t = torch.tensor([value], dtype=torch.float64)
        dist.all_reduce(t)
        return float(t.item()) / self.world_size

    def shutdown(self) -> None:
        if self.enabled and dist.is_initialized():
            dist.destroy_process_group()


def pick_device(name: str, ctx: DistContext) -> torch.device:
    """``auto``: CUDA (the local rank's GPU) when present, else CPU."""
    if name == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda", ctx.local_rank % torch.cuda.device_count())
        return torch.device("cpu")
    return torch.device(name)
