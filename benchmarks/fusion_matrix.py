"""Front ends x drives x {open loop, IMU only, smoothed, smoothed + GNSS}: does the graph help?

    python benchmarks/fusion_matrix.py --data data/sim --split test --out OUT \
        [--front-end hybrid/assets/raci_default.pt baseline:radar-icp baseline:kiss-icp] \
        [--cache C] [--no-gnss] [--set graph.KEY=VALUE ...]

Runs ``hybrid evaluate`` (the library call, one path for every front end, every model with the
same graph settings) and prints, per front end and drive: open-loop and IMU-only drift, the
smoothed drift and its ratio to the better of the two (the fusion target is <= 0.6), the
smoothed + 1 Hz GNSS ATE, and the smoothed trajectory's consistency (NEES per degree of
freedom, 1σ / 2σ coverage of the per-component errors; a Gaussian gives 0.68 / 0.95). Drift is
t_err [%] / r_err [deg/100 m] under the Boreas ``2d`` protocol, with the ``3d`` t_err beside it.
The whole results record lands in ``OUT/results.json``; ``--cache`` keeps the front ends'
relative poses, so a sweep of ``--set graph.*`` reruns only the graph.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hybrid.errors import HybridError  # noqa: E402
from hybrid.pipeline.evaluate import evaluate  # noqa: E402

DEFAULT_FRONT_ENDS = ["hybrid/assets/raci_default.pt", "baseline:radar-icp", "baseline:kiss-icp"]
POSE_DOF = 6


def _fmt(v, spec: str = ".2f") -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def _drift(row: dict | None) -> tuple[str, float | None]:
    if not row or row.get("t_err_pct") is None:
        return "–", None
    t3 = (row.get("kitti_3d") or {}).get("t_err_pct")
    return f"{row['t_err_pct']:.2f} / {row['r_err_deg_per_100m']:.2f} ({_fmt(t3)})", row["t_err_pct"]


def matrix(results: dict) -> str:
    """The Markdown table of :func:`hybrid.pipeline.evaluate.evaluate`'s results record."""
    imu = {s["sequence"]: s.get("open_loop") for s in results.get("imu", {}).get("sequences", [])}
    lines = ["| front end | drive | open loop | IMU only | smoothed | ratio | + GNSS ATE [m] "
             "| NEES/dof | 1σ / 2σ |", "|---|---|---|---|---|---:|---:|---:|---|"]
    for name, res in results.items():
        if name == "imu":
            continue
        ratios = []
        for seq in res["sequences"]:
            ol, ol_t = _drift(seq.get("open_loop"))
            im, im_t = _drift(imu.get(seq["sequence"]))
            sm_row = seq.get("smoothed") or {}
            sm, sm_t = _drift(sm_row)
            best = min(v for v in (ol_t, im_t, math.inf) if v is not None)
            ratio = sm_t / best if sm_t is not None and math.isfinite(best) and best > 0 else None
            if ratio is not None:
                ratios.append(ratio)
            gnss = (seq.get("smoothed_gnss") or {}).get("ate_m")
            nees = sm_row.get("nees")
            lines.append(f"| {name} | {seq['sequence']} | {ol} | {im} | {sm} | {_fmt(ratio)} | "
                         f"{_fmt(gnss)} | {_fmt(None if nees is None else nees / POSE_DOF, '.1f')} | "
                         f"{_fmt(sm_row.get('cov_1sigma'))} / {_fmt(sm_row.get('cov_2sigma'))} |")
        mean = {k: (res["aggregate"].get(k) or {}) for k in ("open_loop", "smoothed", "smoothed_gnss")}
        worst = max(ratios) if ratios else None
        lines.append(f"| **{name}** | **mean** | {_fmt(mean['open_loop'].get('t_err_pct'))} / "
                     f"{_fmt(mean['open_loop'].get('r_err_deg_per_100m'))} | | "
                     f"{_fmt(mean['smoothed'].get('t_err_pct'))} / "
                     f"{_fmt(mean['smoothed'].get('r_err_deg_per_100m'))} | worst {_fmt(worst)} | "
                     f"{_fmt(mean['smoothed_gnss'].get('ate_m'))} | | |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--split", default="test")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--front-end", nargs="+", default=DEFAULT_FRONT_ENDS,
                    help="checkpoints and baseline:NAME specs (as hybrid evaluate --checkpoint)")
    ap.add_argument("--cache", type=Path)
    ap.add_argument("--no-gnss", action="store_true")
    ap.add_argument("--mode", choices=["batch", "incremental"], default="batch")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    try:
        evaluate(list(args.front_end) + ["baseline:imu"], args.data, args.out, split=args.split,
                 use_gnss=not args.no_gnss, overrides=tuple(args.overrides), mode=args.mode,
                 plots=False, cache_dir=args.cache)
    except HybridError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    results = json.loads((args.out / "results.json").read_text())
    print(matrix(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
