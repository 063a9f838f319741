"""The results-study targets, checked on a ``hybrid evaluate`` results.json.

    python benchmarks/check_targets.py RESULTS.json --model raci --soft soft --camera camera-only

Prints, for ``--model``: open-loop t_err / r_err, the smoothed / open-loop ratio, the
smoothed+GNSS ATE (mean and per sequence), NEES, the worst-weather / clear-weather (sunny)
t_err ratio; with ``--soft`` the r_err ratio to the soft-fusion model; with ``--camera`` the
camera-only model's weather ratio. Each line says whether the target is met.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

CLEAR = "sunny"


def _agg(res: dict, model: str, traj: str, key: str):
    return res[model]["aggregate"].get(traj, {}).get(key)


def weather_ratio(res: dict, model: str, traj: str = "open_loop") -> tuple[float, str]:
    per_w = res[model]["aggregate"][traj]["per_weather"]
    worst = max((w for w in per_w if w != CLEAR), key=lambda w: per_w[w]["t_err_pct"])
    return per_w[worst]["t_err_pct"] / per_w[CLEAR]["t_err_pct"], worst


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path)
    ap.add_argument("--model", required=True)
    ap.add_argument("--soft", default=None)
    ap.add_argument("--camera", default=None)
    args = ap.parse_args()
    res = json.loads(args.results.read_text())
    for name in (args.model, args.soft, args.camera):
        if name is not None and name not in res:
            print(f"error: {args.results}: no model {name!r} (has {sorted(res)})", file=sys.stderr)
            return 2
    m = args.model
    rows = []
    t_ol, r_ol = _agg(res, m, "open_loop", "t_err_pct"), _agg(res, m, "open_loop", "r_err_deg_per_100m")
    rows.append(("open loop t_err <= 3 %, r_err <= 1.0 deg/100m", f"{t_ol:.2f} %, {r_ol:.2f}",
                 t_ol <= 3.0 and r_ol <= 1.0))
    if args.soft:
        r_soft = _agg(res, args.soft, "open_loop", "r_err_deg_per_100m")
        rows.append((f"r_err <= 0.9 x {args.soft}", f"{r_ol:.2f} / {r_soft:.2f} = {r_ol / r_soft:.2f}",
                     r_ol / r_soft <= 0.9))
    t_sm = _agg(res, m, "smoothed", "t_err_pct")
    rows.append(("smoothed t_err <= 0.6 x open loop", f"{t_sm:.2f} / {t_ol:.2f} = {t_sm / t_ol:.2f}",
                 t_sm / t_ol <= 0.6))
    seqs = [s for s in res[m]["sequences"] if "smoothed_gnss" in s]
    if seqs:
        ates = [s["smoothed_gnss"]["ate_m"] for s in seqs]
        mean_ate = sum(ates) / len(ates)
        rows.append(("smoothed + GNSS ATE <= 1.0 m",
                     f"mean {mean_ate:.2f} m; <= 1 m on {sum(a <= 1.0 for a in ates)} of {len(ates)}; "
                     f"worst {max(ates):.2f} m", mean_ate <= 1.0))
    ratio, worst = weather_ratio(res, m)
    line = f"{worst} / {CLEAR} = {ratio:.2f}"
    ok = ratio <= 1.5
    if args.camera:
        c_ratio, c_worst = weather_ratio(res, args.camera)
        line += f"; {args.camera}: {c_worst} / {CLEAR} = {c_ratio:.2f}"
        ok = ok and c_ratio > 1.5
    rows.append(("worst weather t_err <= 1.5 x clear (camera-only degrades more)", line, ok))
    nees = _agg(res, m, "smoothed", "nees")
    rows.append(("smoothed NEES within [3, 12] (dimension 6)", f"{nees:.1f}", 3.0 <= nees <= 12.0))
    frame_nees = _agg(res, m, "open_loop", "nees")
    if frame_nees is not None:
        rows.append(("per-frame relative-pose NEES within [3, 12] (the covariance head alone)",
                     f"{frame_nees:.1f}", 3.0 <= frame_nees <= 12.0))
    print(f"targets for {m} ({args.results})")
    for what, value, met in rows:
        print(f"  {'MET   ' if met else 'MISSED'} {what}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
