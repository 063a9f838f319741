"""KISS-ICP next to our radar ICP: open-loop drift and frames/s on whole sequences (prints numbers).

For each sequence (given folders, or drives simulated with ``--simulate SPEC`` at the
simulator's default sensor sizes), both classical baselines of ``hybrid evaluate`` run on every
estimation frame, and the script prints

* the open-loop KITTI errors (``t_err`` %, ``r_err`` deg/100 m, averaged over the 100-800 m
  segments the drive holds) and ATE [m], computed exactly as ``hybrid evaluate``'s open-loop row;
* radar frames per second on one process, PNG decoding and point extraction included.

With ``--no-deskew-row`` a third row runs KISS-ICP without the per-azimuth deskew.

    OMP_NUM_THREADS=1 python benchmarks/bench_kiss_icp.py --simulate procedural:400 \\
        --weather sunny snow [--seed 21] [--keep DIR]
    OMP_NUM_THREADS=1 python benchmarks/bench_kiss_icp.py SEQ [SEQ ...]
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
import warnings
from pathlib import Path

from hybrid.baselines import kiss_icp
from hybrid.config import load_config
from hybrid.data.sequence import BoreasSequence
from hybrid.pipeline.evaluate import ICP_SIGMAS, _icp_relative_poses, _kiss_relative_poses
from hybrid.engine.sources import RelativePoses
from hybrid.metrics import evaluate_trajectory
from hybrid.evaluation import truth_and_open_loop

BASELINES = {"kiss-icp": _kiss_relative_poses, "radar-icp": _icp_relative_poses}


def _kiss_without_deskew(seq: BoreasSequence, cfg) -> RelativePoses:
    import numpy as np

    from hybrid.data.frames import build_frames
    from hybrid.geometry import pose_to_vec

    frames = build_frames(seq, cfg.data)
    T = kiss_icp.relative_poses(frames, seq.load_radar, kiss_icp.KissIcpConfig(deskew=False))
    return RelativePoses(frames=frames, pose=np.array([pose_to_vec(t) for t in T]).reshape(-1, 6),
                         cov=np.tile(np.diag(ICP_SIGMAS**2), (len(frames), 1, 1)), masks={})


def bench_sequence(path: Path, no_deskew_row: bool = False) -> list[dict]:
    cfg = load_config(None)
    seq = BoreasSequence(path, cfg.data)
    rows = []
    runs = dict(BASELINES, **({"kiss-icp (no deskew)": _kiss_without_deskew} if no_deskew_row else {}))
    for name, fn in runs.items():
        t = time.perf_counter()
        rel = fn(seq, cfg)
        wall_s = time.perf_counter() - t
        gt, open_loop = truth_and_open_loop(seq, rel)
        m = evaluate_trajectory("open_loop", open_loop, seq.root, seq.calib.T_applanix_radar,
                                ground_truth=gt).to_dict()
        rows.append({"sequence": seq.name, "baseline": name, "frames": len(rel.frames),
                     "length_m": gt.path_length_m(), "t_err_pct": m["t_err_pct"],
                     "r_err_deg_per_100m": m["r_err_deg_per_100m"], "ate_m": m["ate_m"],
                     "frames_per_s": len(rel.frames) / wall_s})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sequences", nargs="*", type=Path, help="sequence folders")
    ap.add_argument("--simulate", default=None, metavar="SPEC",
                    help="simulate drives of this trajectory spec (e.g. procedural:400)")
    ap.add_argument("--weather", nargs="+", default=["sunny"], help="weathers to simulate")
    ap.add_argument("--seed", type=int, default=21, help="first seed (one per weather)")
    ap.add_argument("--keep", type=Path, default=None, help="simulate into DIR and keep it")
    ap.add_argument("--no-deskew-row", action="store_true",
                    help="also run KISS-ICP without the per-azimuth deskew")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    paths = list(args.sequences)
    tmp = None
    if args.simulate:
        from hybrid.sim.config import SimConfig
        from hybrid.sim.writer import simulate_sequence

        root = args.keep or Path(tmp := tempfile.mkdtemp(prefix="bench_kiss_"))
        sim_cfg = dataclasses.replace(SimConfig(), workers=1)
        for i, weather in enumerate(args.weather):
            paths.append(simulate_sequence(root, args.simulate, weather, args.seed + i, sim_cfg))
    if not paths:
        ap.error("give sequence folders or --simulate SPEC")
    print(f"{'sequence':42s} {'baseline':20s} {'frames':>6s} {'length m':>8s} {'t_err %':>8s} "
          f"{'r_err °/100m':>12s} {'ATE m':>7s} {'frames/s':>8s}")
    for path in paths:
        for r in bench_sequence(path, args.no_deskew_row):
            print(f"{r['sequence']:42s} {r['baseline']:20s} {r['frames']:6d} {r['length_m']:8.1f} "
                  f"{r['t_err_pct']:8.2f} {r['r_err_deg_per_100m']:12.3f} {r['ate_m']:7.2f} "
                  f"{r['frames_per_s']:8.1f}", flush=True)
    if tmp is not None:
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
