"""The engine's per-frame network step (replay) against the batched path (predict_sequence).

    python benchmarks/bench_replay.py [SEQUENCE] [--checkpoint PT] [--chunk 16] [--threads N]

Runs both over the same sequence in one process (same threads), alternately, and prints the
network seconds per frame of each, the speed-up of the batched path, and the largest difference
of their relative poses (they compute the same step: ``tests/test_engine.py``). SEQUENCE defaults
to the main job's simulated drive (``hybrid run-sequence`` writes it to
``out/run-sequence/default-sequence``).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from hybrid.checkpoint import load_model
from hybrid.data.sequence import BoreasSequence
from hybrid.engine.inference import predict_sequence
from hybrid.engine.replay import REPLAY_CPU_THREADS, replay_sequence
from hybrid.pipeline.run_sequence import DEFAULT_CHECKPOINT, default_sequence


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence", type=Path, nargs="?", default=None)
    ap.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT)
    ap.add_argument("--chunk", type=int, default=16, help="frames per batched window")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    model, cfg, _ = load_model(args.checkpoint)
    path = args.sequence or default_sequence(Path("out/run-sequence"))
    seq = BoreasSequence(path, cfg.data)
    times: dict[str, list[float]] = {"engine (replay, per frame)": [], f"batched (chunk {args.chunk})": []}
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        rp = replay_sequence(seq, model, cfg, np.eye(4))
        times["engine (replay, per frame)"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        pred = predict_sequence(model, seq, cfg.data, "cpu", chunk=args.chunk)
        times[f"batched (chunk {args.chunk})"].append(time.perf_counter() - t0)
    n = len(rp.rel.frames)
    print(f"{seq.name}: {n} frames, torch threads: batched {torch.get_num_threads()}, engine "
          f"{REPLAY_CPU_THREADS} (hybrid.engine.replay.REPLAY_CPU_THREADS)")
    best = {k: min(v) for k, v in times.items()}
    for k, v in best.items():
        print(f"  {k:28s} {v:7.1f} s   {1e3 * v / n:7.1f} ms/frame")
    eng, bat = best.values()
    print(f"  batched / engine speed-up    {eng / bat:7.2f} x   (the engine's time includes "
          f"the graph: {1e3 * rp.graph_seconds / n:.1f} ms/frame)")
    print(f"  max |pose difference|        {float(np.max(np.abs(pred.pose - rp.rel.pose))):.2e} "
          "(m, rad)")


if __name__ == "__main__":
    main()
