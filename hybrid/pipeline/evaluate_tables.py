"""The tables of ``hybrid evaluate``: the per-sequence metrics averaged over sequences (overall,
per segment length, per weather, per trajectory; as the paper and pyboreas average), the
frame-error correlation fit, and the Markdown and CSV texts."""
from __future__ import annotations

import csv
import io
from collections import defaultdict
from typing import Any

import numpy as np

from hybrid.consistency import fit_correlated_errors
from hybrid.report import NEES_NOTE, markdown_table

TRAJECTORIES = ("open_loop", "smoothed", "smoothed_gnss")


def _mean(vals: list[float | None]) -> float | None:
    vals = [v for v in vals if v is not None and np.isfinite(v)]
    return float(np.mean(vals)) if vals else None


def aggregate(per_seq: list[dict[str, Any]]) -> dict[str, Any]:
    """Average over sequences: overall, per segment length and per weather, per trajectory."""
    agg: dict[str, Any] = {}
    for traj in TRAJECTORIES:
        rows = [r[traj] for r in per_seq if traj in r]
        if not rows:
            continue
        entry = {k: _mean([r.get(k) for r in rows])
                 for k in ("t_err_pct", "r_err_deg_per_100m", "ate_m", "nees", "cov_1sigma",
                           "cov_2sigma")}
        for key in ("kitti_2d", "kitti_3d"):  # both Boreas protocols, averaged over sequences
            entry[key] = {k: _mean([(r.get(key) or {}).get(k) for r in rows])
                          for k in ("t_err_pct", "r_err_deg_per_100m")}
        by_len: dict[int, list] = defaultdict(list)
        for r in rows:
            for pl in r.get("per_length", []):
                by_len[int(pl["length_m"])].append(pl)
        entry["per_length"] = [{"length_m": L,
                                "t_err_pct": _mean([p["t_err_pct"] for p in ps]),
                                "r_err_deg_per_100m": _mean([p["r_err_deg_per_100m"] for p in ps])}
                               for L, ps in sorted(by_len.items())]
        by_weather: dict[str, list] = defaultdict(list)
        for r in per_seq:
            if traj in r:
                by_weather[r["weather"]].append(r[traj])
        entry["per_weather"] = {w: {"t_err_pct": _mean([x.get("t_err_pct") for x in xs]),
                                    "r_err_deg_per_100m": _mean([x.get("r_err_deg_per_100m")
                                                                 for x in xs]),
                                    "ate_m": _mean([x.get("ate_m") for x in xs]),
                                    "sequences": len(xs)}
                                for w, xs in sorted(by_weather.items())}
        agg[traj] = entry
    acfs = [r["open_loop"]["error_acf"] for r in per_seq if r.get("open_loop", {}).get("error_acf")]
    if acfs and "open_loop" in agg:
        stacked = np.array(acfs, dtype=float)  # None (no pair at that lag) -> NaN
        count = np.sum(np.isfinite(stacked), axis=0)
        acf = np.where(count > 0, np.nansum(stacked, axis=0) / np.maximum(count, 1), np.nan)
        dt_s = float(np.median([r["open_loop"]["frame_dt_s"] for r in per_seq if "frame_dt_s" in r["open_loop"]]))
        c, tau = fit_correlated_errors(acf, dt_s)
        agg["open_loop"]["error_correlation"] = {
            "acf": [None if not np.isfinite(a) else float(a) for a in acf], "frame_dt_s": dt_s,
            "fit_correlation": c, "fit_time_constant_s": tau}
    return agg


ERROR_CORRELATION_NOTE = (
    "Autocorrelation of the normalised frame errors (mean over the 6 axes; 0 = independent, as "
    "plain between factors assume) and the white + Gauss-Markov fit c exp(-lag dt / tau): "
    "candidates for --set graph.learned_error_correlation=c --set "
    "graph.learned_error_time_constant_s=tau (pick on a validation split).")


def _lag(ec: dict, lag: int) -> float | None:
    acf = ec["acf"]
    return acf[lag - 1] if lag <= len(acf) else None


def _csv(rows: list[list[Any]], header: list[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def format_results(results: dict[str, dict[str, Any]]) -> tuple[str, dict[str, str]]:
    """Markdown report and CSV texts from ``{model: {"aggregate": .., "sequences": [..]}}``."""
    md = ["# Evaluation", ""]
    summary, per_len, per_w, per_s = [], [], [], []
    lengths = sorted({pl["length_m"] for r in results.values() for t in r["aggregate"].values()
                      for pl in t["per_length"]})
    for model, r in results.items():
        for traj, a in r["aggregate"].items():
            k3 = a.get("kitti_3d") or {}
            summary.append([model, traj, a["t_err_pct"], a["r_err_deg_per_100m"],
                            k3.get("t_err_pct"), k3.get("r_err_deg_per_100m"), a["ate_m"],
                            a["nees"], a["cov_1sigma"], a["cov_2sigma"]])
            by_len = {pl["length_m"]: pl for pl in a["per_length"]}
            per_len.append([model, traj] + [
                f"{by_len[L]['t_err_pct']:.2f}/{by_len[L]['r_err_deg_per_100m']:.2f}"
                if L in by_len and by_len[L]["t_err_pct"] is not None else None for L in lengths])
            for w, x in a["per_weather"].items():
                per_w.append([model, traj, w, x["t_err_pct"], x["r_err_deg_per_100m"], x["ate_m"],
                              x["sequences"]])
        for s in r["sequences"]:
            for traj in TRAJECTORIES:
                if traj in s:
                    per_s.append([model, s["sequence"], s["weather"], round(s["length_m"], 1),
                                  traj, s[traj].get("t_err_pct"),
                                  s[traj].get("r_err_deg_per_100m"), s[traj].get("ate_m"),
                                  s[traj].get("nees")])
    h_sum = ["model", "trajectory", "t_err 2d [%]", "r_err 2d [deg/100m]", "t_err 3d [%]",
             "r_err 3d [deg/100m]", "ATE [m]", "NEES (6 = ideal)", "1σ cover (0.68)",
             "2σ cover (0.95)"]
    md += ["## Overall (KITTI drift under the Boreas protocols 2d and 3d, averaged over 100–800 m "
           "segments, then sequences; the other tables: protocol 2d)", "",
           markdown_table(h_sum, summary), "", NEES_NOTE, ""]
    md += ["## Per segment length (t_err % / r_err °/100 m)", "",
           markdown_table(["model", "trajectory"] + [f"{L} m" for L in lengths], per_len), ""]
    h_w = ["model", "trajectory", "weather", "t_err [%]", "r_err [deg/100m]", "ATE [m]",
           "sequences"]
    md += ["## Per weather", "", markdown_table(h_w, per_w), ""]
    corr = [[model, *(_lag(ec, lag) for lag in (1, 4, 16)), ec["fit_correlation"], ec["fit_time_constant_s"]]
            for model, r in results.items()
            if (ec := r["aggregate"].get("open_loop", {}).get("error_correlation"))]
    if corr:
        md += ["## Frame-error correlation (open loop)", "",
               markdown_table(["model", "ACF 1 frame", "ACF 4 frames", "ACF 16 frames",
                               "fit c", "fit tau [s]"], corr), "", ERROR_CORRELATION_NOTE, ""]
    h_s = ["model", "sequence", "weather", "length [m]", "trajectory", "t_err [%]",
           "r_err [deg/100m]", "ATE [m]", "NEES"]
    csvs = {"per_sequence.csv": _csv(per_s, h_s), "per_length.csv": _csv(per_len, ["model", "trajectory"] + [str(L) for L in lengths]),
            "per_weather.csv": _csv(per_w, h_w), "summary.csv": _csv(summary, h_sum)}
    return "\n".join(md), csvs
