"""Tune how the factor graph uses a model's covariances, on a validation split.

    python benchmarks/tune_graph.py CKPT --data /work/data/sim --split val --out /tmp/tune \
        [--scales 1 10 100 1000] [--kernels none huber cauchy] [--floors-m 0 0.1] \
        [--floors-rad 0 0.005] [--modes batch incremental]

The network is run once per sequence (relative poses cached in ``OUT/cache``); then every
combination of ``graph.learned_cov_scale`` (a factor on the learned covariances),
``graph.robust_kernel`` (on the learned factors), the sigma floors
``graph.learned_sigma_floor_trans_m`` / ``graph.learned_sigma_floor_rot_rad`` and the solver (batch Levenberg-Marquardt from the composed relative poses, or incremental ISAM2) is
smoothed with and without GNSS through ``hybrid evaluate``. Prints (and writes to
``OUT/tuning.md`` / ``OUT/tuning.csv``) the mean smoothed t_err, its ratio to the open loop, the
smoothed+GNSS ATE (mean and worst sequence) and the smoothed NEES per combination, and the
``-o`` overrides of the best combination for each of the two criteria. Pick on the validation
split, report on the test split: tuning on the test split would flatter the result.
"""
from __future__ import annotations

import argparse
import csv
import io
import itertools
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hybrid.data.fileio import write_text_atomic  # noqa: E402
from hybrid.errors import HybridError  # noqa: E402
from hybrid.pipeline.evaluate import evaluate  # noqa: E402
from hybrid.report import markdown_table  # noqa: E402


def _mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


def summarise(results: dict) -> dict:
    """Mean smoothed t_err, its ratio to open loop, GNSS ATE mean/worst and NEES of one model."""
    (model,) = results.values()
    agg, seqs = model["aggregate"], model["sequences"]
    open_t, smooth_t = agg["open_loop"]["t_err_pct"], agg["smoothed"]["t_err_pct"]
    gnss_ates = [s["smoothed_gnss"]["ate_m"] for s in seqs if "smoothed_gnss" in s]
    return {"open_t_err": open_t, "smoothed_t_err": smooth_t,
            "smoothed_ratio": smooth_t / open_t if open_t and smooth_t is not None else None,
            "smoothed_r_err": agg["smoothed"]["r_err_deg_per_100m"],
            "gnss_ate_mean": _mean(gnss_ates), "gnss_ate_worst": max(gnss_ates, default=None),
            "nees": agg["smoothed"]["nees"], "gnss_nees": agg.get("smoothed_gnss", {}).get("nees")}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--data", type=Path, required=True, help="dataset root or folder of sequences")
    ap.add_argument("--split", default="val", help="split folder under --data (default: val)")
    ap.add_argument("--out", type=Path, required=True, help="output folder (cache, one folder per run)")
    ap.add_argument("--scales", type=float, nargs="+", default=[1.0, 10.0, 100.0, 1000.0])
    ap.add_argument("--kernels", nargs="+", default=["none", "huber", "cauchy"])
    ap.add_argument("--floors-m", type=float, nargs="+", default=[0.0],
                    help="translation sigma floors [m] added in quadrature")
    ap.add_argument("--floors-rad", type=float, nargs="+", default=[0.0],
                    help="rotation sigma floors [rad] added in quadrature")
    ap.add_argument("--modes", nargs="+", default=["batch"], choices=["batch", "incremental"])
    args = ap.parse_args()
    if any(s <= 0 for s in args.scales) or any(f < 0 for f in args.floors_m + args.floors_rad):
        print("error: --scales must be > 0 and --floors-m / --floors-rad >= 0", file=sys.stderr)
        return 2
    if not args.checkpoint.is_file():
        print(f"error: {args.checkpoint}: no such checkpoint", file=sys.stderr)
        return 2
    rows, best = [], {}
    header = ["cov scale", "kernel", "floor [m]", "floor [rad]", "solver", "open t_err [%]",
              "smoothed t_err [%]", "smoothed / open", "smoothed r_err", "GNSS ATE mean [m]",
              "GNSS ATE worst [m]", "NEES smoothed", "NEES GNSS"]
    for scale, kernel, floor, floor_rad, mode in itertools.product(
            args.scales, args.kernels, args.floors_m, args.floors_rad, args.modes):
        overrides = (f"graph.learned_cov_scale={scale}", f"graph.robust_kernel={kernel}",
                     f"graph.learned_sigma_floor_trans_m={floor}",
                     f"graph.learned_sigma_floor_rot_rad={floor_rad}")
        run_dir = args.out / f"scale{scale:g}_{kernel}_floor{floor:g}m_{floor_rad:g}rad_{mode}"
        try:
            evaluate([args.checkpoint], args.data, run_dir, split=args.split, use_gnss=True,
                     overrides=overrides, mode=mode, plots=False, cache_dir=args.out / "cache")
        except HybridError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        s = summarise(json.loads((run_dir / "results.json").read_text()))
        rows.append([scale, kernel, floor, floor_rad, mode, s["open_t_err"], s["smoothed_t_err"], s["smoothed_ratio"],
                     s["smoothed_r_err"], s["gnss_ate_mean"], s["gnss_ate_worst"], s["nees"],
                     s["gnss_nees"]])
        print(markdown_table(header, rows[-1:]).splitlines()[-1], flush=True)
        for key, col in (("smoothed", 6), ("smoothed_gnss", 9)):
            if rows[-1][col] is not None and (key not in best or rows[-1][col] < best[key][col]):
                best[key] = rows[-1]
    lines = [f"# Graph tuning: {args.checkpoint} on {args.data} ({args.split})", "",
             markdown_table(header, rows), ""]
    for key, label in (("smoothed", "smoothed t_err"), ("smoothed_gnss", "smoothed+GNSS mean ATE")):
        if key in best:
            b = best[key]
            lines.append(f"best by {label}: -o graph.learned_cov_scale={b[0]:g} "
                         f"-o graph.robust_kernel={b[1]} -o graph.learned_sigma_floor_trans_m={b[2]:g}"
                         f" -o graph.learned_sigma_floor_rot_rad={b[3]:g} --mode {b[4]}")
        else:
            lines.append(f"best by {label}: n/a (no sequence reached the 100 m KITTI segments)")
    md = "\n".join(lines) + "\n"
    buf = io.StringIO()
    csv.writer(buf).writerows([header] + rows)
    write_text_atomic(args.out / "tuning.md", md)
    write_text_atomic(args.out / "tuning.csv", buf.getvalue())
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
