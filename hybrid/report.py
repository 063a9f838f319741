"""Plain-text and Markdown tables of metrics (the CLI prints these; no plotting here)."""
from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

from hybrid.errors import DataError
from hybrid.kitti import KittiResult
from hybrid.metrics import ProtocolResult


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


def format_protocol_result(result: ProtocolResult, source: Any = "") -> str:
    """``hybrid metrics``' output: the protocol line, then :func:`format_kitti_table`.

    Raises:
        DataError: the drift is undefined (ground truth not longer than 100 m).
    """
    p = result.protocol
    if result.kitti is None:
        raise DataError(f"{source}: the ground truth matched over {len(result.ground_truth)} poses "
                        f"is not longer than 100 m: no KITTI drift under protocol {p.value}")
    head = (f"protocol {p.value} ({p.frame} frame), {len(result.ground_truth)} poses, "
            f"{result.ground_truth.path_length_m():.1f} m")
    return head + "\n\n" + format_kitti_table(result.kitti)


NEES_NOTE = ("NEES (1 per dimension = consistent): open_loop, each frame's relative pose against "
             "its own covariance; smoothed rows, the trajectory's marginal pose covariances.")


def format_comparison(metrics: Mapping[str, Mapping[str, Any]]) -> str:
    """Open-loop vs smoothed (vs smoothed+GNSS) table of ``run-sequence``'s metrics.json: the
    drift under both Boreas protocols, ATE and NEES, then the 2d drift per segment length."""
    names = [n for n in ("open_loop", "smoothed", "smoothed_gnss") if n in metrics]
    headers = ["trajectory", "t_err 2d [%]", "r_err 2d [deg/100m]", "t_err 3d [%]",
               "r_err 3d [deg/100m]", "ATE [m]", "NEES/6"]
    rows = []
    for n in names:
        m = metrics[n]
        k2, k3 = m.get("kitti_2d") or {}, m.get("kitti_3d") or {}
        nees = m.get("nees")
        rows.append((n, k2.get("t_err_pct"), k2.get("r_err_deg_per_100m"), k3.get("t_err_pct"),
                     k3.get("r_err_deg_per_100m"), m.get("ate_m"),
                     None if nees is None else nees / 6.0))
    out = [markdown_table(headers, rows)]
    if any(metrics[n].get("nees") is not None for n in names):
        out.append(NEES_NOTE)
    for key in ("kitti_2d", "kitti_3d"):
        per_name = {n: (metrics[n].get(key) or {}).get("per_length", []) for n in names}
        lengths = sorted({int(r["length_m"]) for rows_ in per_name.values() for r in rows_})
        if not lengths:
            continue
        per = []
        for n in names:
            by_len = {int(r["length_m"]): r for r in per_name[n]}
            per.append([n] + [by_len[L]["t_err_pct"] if L in by_len else None for L in lengths])
        out.append(f"t_err [%] per segment length [m], protocol {key[-2:]}:")
        out.append(markdown_table(["trajectory"] + [str(L) for L in lengths], per, 2))
    return "\n\n".join(out)
