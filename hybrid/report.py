"""Plain-text and Markdown tables of metrics (the CLI prints these; no plotting here)."""
from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

from hybrid.metrics import KittiResult


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        return f"{value:.{digits}f}"
    return str(value)


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence[Any]], digits: int = 3) -> str:
    """A GitHub-Markdown table; floats with ``digits`` decimals, None/NaN as '-'."""
    cells = [[_fmt(v, digits) for v in row] for row in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h)
              for i, h in enumerate(headers)]
    line = lambda r: "| " + " | ".join(c.rjust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    sep = "|" + "|".join("-" * (w + 1) + ":" for w in widths) + "|"
    return "\n".join([line(list(headers)), sep] + [line(r) for r in cells])


def format_kitti_table(result: KittiResult) -> str:
    """Per-segment-length KITTI table plus the average, as printed by ``hybrid metrics``."""
    rows = [(int(r["length_m"]), r["t_err_pct"], r["r_err_deg_per_100m"], int(r["n_segments"]))
            for r in result.per_length]
    rows.append(("mean", result.t_err_pct, result.r_err_deg_per_100m, result.n_segments))
    table = markdown_table(["length [m]", "t_err [%]", "r_err [deg/100m]", "segments"], rows, 4)
    return table + f"\n\nr_err = {result.r_err_deg_per_m:.6f} deg/m"


NEES_NOTE = ("NEES (1 per dimension = consistent): open_loop, each frame's relative pose against "
             "its own covariance; smoothed rows, the trajectory's marginal pose covariances.")


def format_comparison(metrics: Mapping[str, Mapping[str, Any]]) -> str:
    """Open-loop vs smoothed (vs smoothed+GNSS) table of ``run-sequence``'s metrics.json."""
    names = [n for n in ("open_loop", "smoothed", "smoothed_gnss") if n in metrics]
    lengths = sorted({int(r["length_m"]) for n in names for r in metrics[n].get("per_length", [])})
    headers = ["trajectory", "t_err [%]", "r_err [deg/100m]", "ATE [m]", "NEES/6"]
    rows = []
    for n in names:
        m = metrics[n]
        nees = m.get("nees")
        rows.append((n, m.get("t_err_pct"), m.get("r_err_deg_per_100m"), m.get("ate_m"),
                     None if nees is None else nees / 6.0))
    out = [markdown_table(headers, rows)]
    if any(metrics[n].get("nees") is not None for n in names):
        out.append(NEES_NOTE)
    if lengths:
        per = []
        for n in names:
            by_len = {int(r["length_m"]): r for r in metrics[n].get("per_length", [])}
            per.append([n] + [by_len[L]["t_err_pct"] if L in by_len else None for L in lengths])
        out.append("t_err [%] per segment length [m]:")
        out.append(markdown_table(["trajectory"] + [str(L) for L in lengths], per, 2))
    return "\n\n".join(out)
