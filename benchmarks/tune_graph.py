"""Tune how the factor graph uses a model's relative poses, on a validation split.

    python benchmarks/tune_graph.py CKPT --data /work/data/sim --split val --out /tmp/tune \
        [--grid graph.learned_cov_scale=1,10,100] [--grid graph.robust_kernel=none,cauchy] \
        [--grid graph.batch_init=composed,incremental] [--modes batch incremental]

The network is run once per sequence (relative poses cached in ``OUT/cache``); then every
combination of the ``--grid`` values (any ``graph.*`` setting: the factor on the learned
covariances, the robust kernel on the learned factors, sigma floors, the batch start, ...) and
of the solver is smoothed with and without GNSS through ``hybrid evaluate``. Prints (and writes
to ``OUT/tuning.md`` / ``OUT/tuning.csv``) the mean smoothed t_err, its ratio to the open loop,
the smoothed+GNSS ATE (mean and worst sequence) and the NEES per combination, and the overrides
of the best combination by smoothed t_err and by smoothed+GNSS ATE. Pick on the validation
split, report on the test split: tuning on the test split would flatter the result.

``--write-checkpoint OUT.pt`` saves a copy of the checkpoint whose stored ``graph`` settings are
the best combination by ``--select`` (the checkpoint's config is the base of every command that
loads it, so ``hybrid run-sequence`` / ``evaluate`` then smooth with them); the tuning is noted
in its ``metrics["graph_tuning"]``. The solver is not stored (it is a command-line choice).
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

from hybrid.config import config_from_dict, config_to_dict  # noqa: E402
from hybrid.configio import merge, parse_overrides  # noqa: E402
from hybrid.data.fileio import write_text_atomic  # noqa: E402
from hybrid.errors import HybridError  # noqa: E402
from hybrid.pipeline.evaluate import evaluate  # noqa: E402
from hybrid.report import markdown_table  # noqa: E402

DEFAULT_GRID = ["graph.learned_cov_scale=1,10,100,1000", "graph.robust_kernel=none,cauchy"]


def parse_grid(items: list[str]) -> dict[str, list[str]]:
    """``["graph.key=a,b", ...]`` -> ``{"graph.key": ["a", "b"], ...}``; only ``graph.*`` keys
    (the cached network outputs do not depend on them)."""
    grid: dict[str, list[str]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        key = key.strip()
        vals = [v.strip() for v in values.split(",") if v.strip()]
        if not sep or not key.startswith("graph.") or not vals:
            raise ValueError(f"--grid {item!r}: expected graph.KEY=V1[,V2...]")
        if key in grid:
            raise ValueError(f"--grid {item!r}: {key} given twice")
        grid[key] = vals
    return grid


def write_tuned_checkpoint(src: Path, dst: Path, overrides: list[str], note: str) -> Path:
    """Copy of checkpoint ``src`` with ``overrides`` in its stored config (``graph.*``, or the
    calibration ``model.covariance_sigma_scale`` of benchmarks/calibrate_covariance.py; weights,
    loss weights and metrics kept; optimizer and RNG state dropped: a file to ship, not to
    resume)."""
    from hybrid.checkpoint import load_checkpoint, save_checkpoint

    ckpt = load_checkpoint(src)
    config = config_from_dict(merge(config_to_dict(ckpt.config), parse_overrides(overrides)))
    metrics = dict(ckpt.metrics or {})
    metrics["graph_tuning"] = note
    return save_checkpoint(dst, config=config, model_state=ckpt.model_state, epoch=ckpt.epoch,
                           loss_weights=ckpt.loss_weights, metrics=metrics)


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
    ap.add_argument("--grid", action="append", default=None, metavar="graph.KEY=V1,V2",
                    help=f"values of one graph setting to try (repeatable; default: {DEFAULT_GRID})")
    ap.add_argument("--modes", nargs="+", default=["batch"], choices=["batch", "incremental"])
    ap.add_argument("--write-checkpoint", type=Path, default=None, metavar="OUT.pt",
                    help="save the checkpoint with the best graph settings stored in its config")
    ap.add_argument("--select", choices=["smoothed", "smoothed_gnss"], default="smoothed",
                    help="criterion for --write-checkpoint: smoothed t_err or smoothed+GNSS ATE")
    args = ap.parse_args()
    try:
        grid = parse_grid(args.grid or DEFAULT_GRID)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if not args.checkpoint.is_file():
        print(f"error: {args.checkpoint}: no such checkpoint", file=sys.stderr)
        return 2
    keys = list(grid)
    header = [k[len("graph."):] for k in keys] + [
        "solver", "open t_err [%]", "smoothed t_err [%]", "smoothed / open", "smoothed r_err",
        "GNSS ATE mean [m]", "GNSS ATE worst [m]", "NEES smoothed", "NEES GNSS"]
    n = len(keys)
    rows, best = [], {}
    for combo in itertools.product(*grid.values(), args.modes):
        values, mode = combo[:n], combo[n]
        overrides = tuple(f"{k}={v}" for k, v in zip(keys, values))
        run_dir = args.out / ("_".join(f"{k[len('graph.'):]}-{v}" for k, v in zip(keys, values))
                              + f"_{mode}")
        try:
            evaluate([args.checkpoint], args.data, run_dir, split=args.split, use_gnss=True,
                     overrides=overrides, mode=mode, plots=False, cache_dir=args.out / "cache")
        except HybridError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        s = summarise(json.loads((run_dir / "results.json").read_text()))
        rows.append(list(values) + [mode, s["open_t_err"], s["smoothed_t_err"], s["smoothed_ratio"],
                                    s["smoothed_r_err"], s["gnss_ate_mean"], s["gnss_ate_worst"],
                                    s["nees"], s["gnss_nees"]])
        print(markdown_table(header, rows[-1:]).splitlines()[-1], flush=True)
        for key, col in (("smoothed", n + 2), ("smoothed_gnss", n + 5)):
            if rows[-1][col] is not None and (key not in best or rows[-1][col] < best[key][col]):
                best[key] = rows[-1]
    lines = [f"# Graph tuning: {args.checkpoint} on {args.data} ({args.split})", "",
             markdown_table(header, rows), ""]
    for key, label in (("smoothed", "smoothed t_err"), ("smoothed_gnss", "smoothed+GNSS mean ATE")):
        if key in best:
            b = best[key]
            lines.append(f"best by {label}: " + " ".join(f"--set {k}={v}" for k, v in zip(keys, b))
                         + f" --mode {b[n]}")
        else:
            lines.append(f"best by {label}: n/a (no sequence reached the 100 m KITTI segments)")
    if args.write_checkpoint is not None:
        if args.select not in best:
            print(f"error: --write-checkpoint: no combination has a {args.select} result",
                  file=sys.stderr)
            return 2
        chosen = [f"{k}={v}" for k, v in zip(keys, best[args.select])]
        note = (f"{' '.join(chosen)}: best by {args.select} on {args.data} ({args.split}) of "
                f"{len(rows)} combinations (benchmarks/tune_graph.py)")
        try:
            write_tuned_checkpoint(args.checkpoint, args.write_checkpoint, chosen, note)
        except HybridError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        lines.append(f"written: {args.write_checkpoint} with {' '.join(chosen)}")
    md = "\n".join(lines) + "\n"
    buf = io.StringIO()
    csv.writer(buf).writerows([header] + rows)
    write_text_atomic(args.out / "tuning.md", md)
    write_text_atomic(args.out / "tuning.csv", buf.getvalue())
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
