"""KISS-ICP next to our radar ICP: open-loop drift and frames/s on whole sequences (prints numbers).

For each sequence (given folders, or drives simulated with ``--simulate SPEC`` at the
simulator's default sensor sizes), both classical baselines of ``hybrid evaluate`` run on every
estimation frame, and the script prints

* the open-loop KITTI errors (``t_err`` %, ``r_err`` deg/100 m, averaged over the 100-800 m
  segments the drive holds) and ATE [m], computed exactly as ``hybrid evaluate``'s open-loop row;
* radar frames per second on one process, PNG decoding and point extraction included (through the engine, as ``hybrid evaluate``
  runs them: the IMU messages are pushed too).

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

import numpy as np

from hybrid.baselines.kiss_icp import KissIcpConfig
from hybrid.config import load_config
from hybrid.data.sequence import BoreasSequence
from hybrid.engine.replay import replay_sequence
from hybrid.engine.smoothing import pose_frame_extrinsic
from hybrid.engine.sources import RelativePoses
from hybrid.evaluation import truth_and_open_loop
from hybrid.front_ends.kiss_icp import KissIcpFrontEnd
from hybrid.front_ends.radar_icp import RadarIcpFrontEnd
from hybrid.metrics import evaluate_trajectory

# the front ends of hybrid evaluate's baseline:kiss-icp / baseline:radar-icp
BASELINES = {"kiss-icp": lambda T_b_r, T_b_p: KissIcpFrontEnd(T_b_r, T_b_p),
             "radar-icp": lambda T_b_r, T_b_p: RadarIcpFrontEnd(T_b_r, T_b_p)}
NO_DESKEW = {"kiss-icp (no deskew)": lambda T_b_r, T_b_p: KissIcpFrontEnd(
    T_b_r, T_b_p, KissIcpConfig(deskew=False))}


def _relative_poses(seq: BoreasSequence, cfg, make) -> RelativePoses:
    """The front end's relative poses through the engine, as hybrid evaluate runs it."""
    front_end = make(seq.calib.T_applanix_radar, pose_frame_extrinsic(seq.calib, cfg.data))
    return replay_sequence(seq, None, cfg, np.eye(4), front_end=front_end).rel


def bench_sequence(path: Path, no_deskew_row: bool = False) -> list[dict]:
    cfg = load_config(None)
    seq = BoreasSequence(path, cfg.data)
    rows = []
    runs = dict(BASELINES, **(NO_DESKEW if no_deskew_row else {}))
    for name, make in runs.items():
        t = time.perf_counter()
        rel = _relative_poses(seq, cfg, make)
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
