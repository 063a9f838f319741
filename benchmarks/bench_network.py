"""Benchmark RaCI-Net on this machine's CPU (prints numbers, asserts nothing).

For the ``model:`` sections of ``configs/default.yaml`` and ``configs/paper.yaml`` (plus variants
given with ``--case``) it prints: parameters per block; forward and forward+backward time per
window sample and per frame; the peak resident memory above the post-setup baseline (each case
runs in a fresh process so that ``ru_maxrss`` is its own); and the cost of the dense radar
matcher alone (multiply-adds, size of one probability block, time).

    OMP_NUM_THREADS=1 python benchmarks/bench_network.py            # all cases
    python benchmarks/bench_network.py --case default --threads 2

Radar runs at 4 Hz, so 250 ms per frame is real time (DESIGN §8).
"""
from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import resource
import time
from pathlib import Path
from typing import Any

import torch

from hybrid.configio import build_dataclass, read_yaml
from network.config import ModelConfig
from network.keypoints import softmax_match
from network.raci_net import RaciNet

REPO = Path(__file__).resolve().parents[1]
_PAGE_KB = resource.getpagesize() // 1024


def model_config(yaml_name: str, **overrides: Any) -> ModelConfig:
    """The ``model:`` section of ``configs/<yaml_name>`` with dataclass field overrides."""
    raw = read_yaml(REPO / "configs" / yaml_name).get("model", {}) or {}
    return dataclasses.replace(build_dataclass(ModelConfig, raw, "model"), **overrides)


# name -> (yaml, overrides, batch, frames W, reps)
CASES: dict[str, tuple[str, dict[str, Any], int, int, int]] = {
    "default": ("default.yaml", {}, 4, 4, 3),
    "default-cam128x160": ("default.yaml", {"camera_height": 128, "camera_width": 160}, 4, 4, 2),
    "default-stride1": ("default.yaml", {"radar_match_stride": 1}, 4, 4, 2),
    "default-stride4": ("default.yaml", {"radar_match_stride": 4}, 4, 4, 2),
    "default-unet8-64": ("default.yaml", {"radar_unet_channels": (8, 16, 32, 64)}, 4, 4, 2),
    "paper": ("paper.yaml", {}, 1, 2, 1),
}


def _rss_kb() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * _PAGE_KB


def _inputs(cfg: ModelConfig, batch: int, frames: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return {
        "radar": torch.rand(batch, frames + 1, 1, cfg.radar_px, cfg.radar_px, generator=g),
        "camera": torch.rand(batch, frames + 1, 3, cfg.camera_height, cfg.camera_width, generator=g),
        "imu": torch.randn(batch, frames, cfg.imu_samples, 6, generator=g),
    }


def _timed(fn, reps: int) -> float:
    """Median seconds of ``reps`` calls."""
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return sorted(times)[len(times) // 2]


def _matcher_cost(cfg: ModelConfig, pairs: int, reps: int) -> dict[str, float]:
    """Time of the dense matcher alone (forward and forward+backward) for ``pairs`` scan pairs."""
    n_kp = cfg.radar_keypoints
    channels = sum(cfg.radar_unet_channels)
    cells_side = cfg.radar_px // cfg.radar_match_stride
    g = torch.Generator().manual_seed(1)
    desc = torch.nn.functional.normalize(torch.randn(pairs, n_kp, channels, generator=g), dim=-1)
    desc_map = torch.nn.functional.normalize(torch.randn(pairs, channels, cells_side, cells_side, generator=g), dim=1)

    def fwd() -> None:
        with torch.no_grad():
            softmax_match(desc, desc_map, cfg.radar_match_stride, cfg.radar_match_temperature, cfg.radar_match_chunk)

    def fwd_bwd() -> None:
        d, m = desc.clone().requires_grad_(True), desc_map.clone().requires_grad_(True)
        softmax_match(d, m, cfg.radar_match_stride, cfg.radar_match_temperature, cfg.radar_match_chunk).sum().backward()

    block_rows = n_kp if cfg.radar_match_chunk <= 0 else min(cfg.radar_match_chunk, n_kp)
    return {
        "gmac_per_frame": 2 * n_kp * cells_side ** 2 * channels / 1e9,  # logits + weighted mean (~C+2)
        "block_mb": block_rows * cells_side ** 2 * 4 / 2 ** 20,
        "fwd_ms_per_frame": 1e3 * _timed(fwd, reps) / pairs,
        "fwd_bwd_ms_per_frame": 1e3 * _timed(fwd_bwd, reps) / pairs,
    }


def run_case(name: str, threads: int, queue: "mp.Queue[dict[str, Any]]") -> None:
    """Measure one case (runs in its own process)."""
    torch.set_num_threads(threads)
    yaml_name, overrides, batch, frames, reps = CASES[name]
    cfg = model_config(yaml_name, **overrides)
    torch.manual_seed(0)
    net = RaciNet(cfg)
    x = _inputs(cfg, batch, frames)
    out: dict[str, Any] = {"name": name, "batch": batch, "frames": frames, "reps": reps, "threads": threads,
                           "params": net.encoder_parameters(),
                           "sizes": f"radar {cfg.radar_px}px@{cfg.radar_res_m}m stride {cfg.radar_match_stride} "
                                    f"chunk {cfg.radar_match_chunk}, N={cfg.radar_keypoints}; camera "
                                    f"{cfg.camera_height}x{cfg.camera_width}, {cfg.camera_iters} iters"}
    base_kb = _rss_kb()

    def forward() -> None:
        with torch.no_grad():
            net(**x)

    def forward_backward() -> None:
        net.zero_grad(set_to_none=True)
        o = net(**x)
        (o.pose.square().sum() + o.log_var.sum() + o.radar_pose_aux.square().sum()).backward()

    net.eval()
    forward()  # warm-up
    out["fwd_ms_per_frame"] = 1e3 * _timed(forward, reps) / (batch * frames)
    fwd_peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    net.train()
    out["fwd_bwd_ms_per_frame"] = 1e3 * _timed(forward_backward, reps) / (batch * frames)
    out["fwd_peak_mb"] = (fwd_peak_kb - base_kb) / 1024
    out["fwd_bwd_peak_mb"] = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base_kb) / 1024
    out["matcher"] = _matcher_cost(cfg, pairs=batch * frames, reps=reps)
    queue.put(out)


def _print(r: dict[str, Any]) -> None:
    b, w = r["batch"], r["frames"]
    print(f"\n== {r['name']}: {r['sizes']}; batch {b} x window {w}, median of {r['reps']}, {r['threads']} thread(s)")
    print("  parameters: " + ", ".join(f"{k} {v:,}" for k, v in r["params"].items()))
    print(f"  forward          {r['fwd_ms_per_frame']:9.1f} ms/frame  {r['fwd_ms_per_frame'] * w:9.1f} ms/sample"
          f"  peak +{r['fwd_peak_mb']:.0f} MB")
    print(f"  forward+backward {r['fwd_bwd_ms_per_frame']:9.1f} ms/frame  {r['fwd_bwd_ms_per_frame'] * w:9.1f} ms/sample"
          f"  peak +{r['fwd_bwd_peak_mb']:.0f} MB")
    m = r["matcher"]
    print(f"  radar matcher    {m['gmac_per_frame']:.2f} GMAC/frame, block {m['block_mb']:.1f} MB; "
          f"fwd {m['fwd_ms_per_frame']:.1f} ms/frame, fwd+bwd {m['fwd_bwd_ms_per_frame']:.1f} ms/frame")
    frames_per_hour = 3600e3 / r["fwd_bwd_ms_per_frame"]
    print(f"  training throughput ~{frames_per_hour:,.0f} frames/hour (fwd+bwd only)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", action="append", choices=sorted(CASES), help="repeatable; default: all")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    ctx = mp.get_context("spawn")
    print(f"torch {torch.__version__}, CPU threads per case: {args.threads}")
    for name in args.case or list(CASES):
        queue = ctx.Queue()
        proc = ctx.Process(target=run_case, args=(name, args.threads, queue))
        proc.start()
        proc.join()
        if proc.exitcode != 0:
            print(f"\n== {name}: failed (exit code {proc.exitcode}; out of memory?)")
            continue
        _print(queue.get())


if __name__ == "__main__":
    main()
