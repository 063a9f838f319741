"""Evaluate trajectory files with the Boreas devkit itself (run in a venv with asrl-pyboreas and evo).

Not a project module: it imports only pyboreas, evo and numpy, so that the values it prints are
the devkit's, not the project's. ``benchmarks/pyboreas_values.py`` runs it.

    python benchmarks/pyboreas_eval.py SPEC.json  ->  JSON on stdout

SPEC: ``{"cases": [{"name", "kind": "kitti", "pred", "gt_file" (optional), "sequence_root",
"sequence", "dim"}, {"name", "kind": "ape", "ref", "est"}]}``.

``kitti``: pyboreas' own ground truth (``get_sequence_poses_gt``, dim 2 or 3) restricted to the
stamps of the prediction file (read with ``read_traj_file``), then ``compute_kitti_metrics`` and,
per segment length, ``calc_sequence_errors`` + ``get_stats``. The prediction must sit exactly on
a run of consecutive ground-truth stamps. With ``gt_file`` it also reports how far that file's
poses are from pyboreas' ground truth. ``ape``: ``evo_ape tum REF EST -a`` (translation RMSE).
"""
from __future__ import annotations

import contextlib
import io
import json
import sys

import numpy as np
from pyboreas.utils.odometry import (calc_sequence_errors, compute_kitti_metrics, get_sequence_poses_gt,
                                     get_stats, read_traj_file)


def _gt_us(t: int) -> float:
    # radar_poses.csv stamps are ns, the others µs; pyboreas parses them through float64, so a
    # 19-digit ns stamp comes back within a few hundred ns of the file's (hence the 2 µs match, with the µs truncation).
    return t / 1000 if t > 10**17 else float(t)


def kitti_case(case: dict) -> dict:
    dim = int(case["dim"])
    T_pred, t_pred = read_traj_file(case["pred"])
    with contextlib.redirect_stdout(io.StringIO()):
        T_gt, t_gt, _, _ = get_sequence_poses_gt(case["sequence_root"], [case["sequence"] + ".txt"], dim)
    t_gt_us = np.array([_gt_us(int(t)) for t in t_gt])
    i0 = int(np.argmin(np.abs(t_gt_us - t_pred[0])))
    sel = list(range(i0, i0 + len(t_pred)))
    if sel[-1] >= len(t_gt_us) or np.max(np.abs(t_gt_us[sel] - np.array(t_pred))) >= 2.0:
        raise SystemExit(f"{case['pred']}: stamps are not a run of consecutive ground-truth stamps")
    T_gt = [T_gt[i] for i in sel]
    n = len(T_gt)
    step = 10 if dim == 3 else 4
    err, lengths = calc_sequence_errors(T_gt, T_pred, step)
    if all(any(e[3] == L for e in err) for L in lengths):
        with contextlib.redirect_stdout(io.StringIO()):
            t_err, r_err, _ = compute_kitti_metrics(T_gt, T_pred, [n], [n], [case["name"]], "",
                                                    dim, [(0, n)])
    else:
        # compute_kitti_metrics divides by the segment count of every length 100..800 m: on a
        # sequence shorter than 800 m, average its own segment errors as get_stats does.
        t_err = 100.0 * float(np.mean([e[2] for e in err]))
        r_err = float(np.degrees(np.mean([e[1] for e in err])))
    per_length = []
    for L in lengths:
        rows = [e for e in err if e[3] == L]
        if rows:
            t_l, r_l, _, _ = get_stats(rows, [L])
            per_length.append({"length_m": L, "t_err_pct": float(t_l), "r_err_deg_per_m": float(r_l),
                               "n_segments": len(rows)})
    out = {"t_err_pct": float(t_err), "r_err_deg_per_m": float(r_err), "n_segments": len(err),
           "function": "compute_kitti_metrics" if len(per_length) == len(lengths)
           else "calc_sequence_errors",
           "n_poses": n, "per_length": per_length}
    if case.get("gt_file"):
        T_file, t_file = read_traj_file(case["gt_file"])
        if list(t_file) != list(t_pred):
            raise SystemExit(f"{case['gt_file']}: stamps differ from {case['pred']}")
        out["gt_file_max_abs_diff"] = float(max(np.max(np.abs(a - b)) for a, b in zip(T_file, T_gt)))
    return out


def ape_case(case: dict) -> dict:
    from evo.core import metrics, sync
    from evo.tools import file_interface

    ref = file_interface.read_tum_trajectory_file(case["ref"])
    est = file_interface.read_tum_trajectory_file(case["est"])
    ref, est = sync.associate_trajectories(ref, est)
    est.align(ref, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return {"ape_rmse_m": float(ape.get_statistic(metrics.StatisticsType.rmse)),
            "n_poses": int(ref.num_poses)}


def main(spec_path: str) -> None:
    spec = json.loads(open(spec_path, encoding="utf-8").read())
    out = {}
    for case in spec["cases"]:
        out[case["name"]] = kitti_case(case) if case["kind"] == "kitti" else ape_case(case)
    json.dump(out, sys.stdout, indent=2)


if __name__ == "__main__":
    main(sys.argv[1])
